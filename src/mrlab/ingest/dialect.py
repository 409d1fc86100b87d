"""The CSV dialect of a log: its delimiter (comma, semicolon, tab or pipe) and its decimal
mark (point, or comma as European lab software writes `0,25;1,5`). The delimiter comes
from the standard library's `csv.Sniffer` over the first lines, restricted to those four
and checked against the header; the decimal mark from the data cells."""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass

DELIMITERS = ",;\t|"
_DECIMAL_COMMA = re.compile(r"^[+-]?\d+,\d+(?:[eE][+-]?\d+)?$")
_DECIMAL_POINT = re.compile(r"^[+-]?(?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?$")


@dataclass(frozen=True)
class Dialect:
    delimiter: str = ","
    decimal: str = "."


def sniff(header: str, lines: list[str]) -> Dialect:
    """The dialect of a CSV whose header line is `header` and whose next lines (a few, to
    judge by) are `lines`. A file with a single column has no delimiter to find: comma."""
    delimiter = _delimiter(header, lines)
    return Dialect(delimiter, _decimal(delimiter, lines))


def _delimiter(header: str, lines: list[str]) -> str:
    sample = "\n".join([header, *lines[:20]])
    try:
        found = csv.Sniffer().sniff(sample, delimiters=DELIMITERS).delimiter
    except csv.Error:
        found = None
    if found and header.count(found) > 0:
        return found
    # the sniffer gives up on short or ragged samples: the delimiter the header uses most
    counts = {d: header.count(d) for d in DELIMITERS}
    best = max(counts, key=lambda d: (counts[d], -DELIMITERS.index(d)))
    return best if counts[best] else ","


def _decimal(delimiter: str, lines: list[str]) -> str:
    """',' when the delimiter is not a comma and most numbers are written `1,5`."""
    if delimiter == ",":
        return "."
    comma = point = 0
    for line in lines[:50]:
        for cell in line.split(delimiter):
            c = cell.strip().strip('"')
            comma += bool(_DECIMAL_COMMA.match(c))
            point += bool(_DECIMAL_POINT.match(c))
    return "," if comma > point else "."  # the mark most cells use; a stray other one is then refused
