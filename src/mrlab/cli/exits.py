"""Exit statuses of the `mrlab` command, one meaning each (listed in the README), and the
status of an error, derived from the HTTP status its class carries (`mrlab.errors`) so a
new error class needs no entry here."""

from __future__ import annotations

OK = 0
ERROR = 1  # the command could not do its work: a device fault, a failed session, an I/O error, a crash
USAGE = 2  # the command line itself: an unknown command or option, a missing or malformed argument
NOT_FOUND = 3  # no such run, file, token, topic or report
BAD_INPUT = 4  # the input was refused: a file that does not parse, a metadata value out of range
SPEC_FAILED = 5  # the work was done and a check failed: a verdict 'fail', a nightly regression,
#                  an estimator that missed its accuracy, catalog inconsistencies found by fsck
CONFLICT = 6  # the current state does not allow it: a session already running, the last admin token
UNAVAILABLE = 7  # a device, catalog, scheduler or worker needed did not answer, or the catalog is not this folder's
INTERRUPTED = 130  # Ctrl-C (128 + SIGINT)
BROKEN_PIPE = 141  # the reader of the output went away (`mrlab runs ls | head`): 128 + SIGPIPE, quietly

MEANINGS: dict[int, str] = {
    OK: "success",
    ERROR: "the command could not do its work (device fault, failed session, I/O error, crash)",
    USAGE: "bad command line: unknown command or option, missing or malformed argument",
    NOT_FOUND: "no such run, file, token, topic or report",
    BAD_INPUT: "input refused: a file that does not parse, a value out of range (the message names file, row, field)",
    SPEC_FAILED: "done, and a check failed: verdict 'fail', nightly regression, accuracy miss, fsck inconsistencies",
    CONFLICT: "the current state does not allow it (a session already running, the last admin token)",
    UNAVAILABLE: "a device, catalog, scheduler or worker did not answer, or the catalog is not the data folder's",
    INTERRUPTED: "interrupted (Ctrl-C)",
    BROKEN_PIPE: "the output's reader closed the pipe (nothing printed about it)",
}


def of_status(status: int) -> int:
    """The exit status of an error that would answer HTTP `status`."""
    if status == 404:
        return NOT_FOUND
    if status == 409:
        return CONFLICT
    if status in (429, 503, 504):
        return UNAVAILABLE
    if 400 <= status < 500:
        return BAD_INPUT
    return ERROR


def of_exception(exc: BaseException) -> int:
    """The exit status for an error a command raised."""
    from mrlab.api.problem_types import (
        status_of,  # deferred: start-up of every mrlab command (issue 19); the API's table: one status per error type
    )
    from mrlab.errors import MrlabError  # deferred: start-up of every mrlab command (issue 19)

    if isinstance(exc, MrlabError):
        return of_status(status_of(exc))
    if isinstance(exc, FileNotFoundError):
        return NOT_FOUND
    if isinstance(exc, ValueError):  # a value a core refused (pydantic's ValidationError is one)
        return BAD_INPUT
    return ERROR
