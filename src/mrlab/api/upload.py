"""Streaming multipart receiver: the upload goes to disk as it arrives (hashed on the
way, size-limited), never whole in memory. Small form fields are collected as text,
within bounds on the number of parts, each part's headers and the text held in memory."""

from __future__ import annotations

import hashlib
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from pathlib import Path

from python_multipart.multipart import MultipartParseError, MultipartParser, parse_options_header

from mrlab.errors import BadUpload, PayloadTooLarge, UnsupportedMedia

FILE_FIELDS = ("file", "profile")
REPEATABLE_FILE_FIELDS = ("file",)  # a DICOM series as several `file` parts (every part kept in `parts`)  # a part's headers are bounded by python-multipart (size and count)


@dataclass(frozen=True)
class FormLimits:
    """Bounds on a form's parts (Settings.max_form_*); file parts are bounded by max_bytes."""

    fields: int = 64
    field_bytes: int = 64 * 1024
    text_bytes: int = 1024**2
    file_bytes: dict[str, int] = field(default_factory=dict)  # part name -> largest file, e.g. profile

    @classmethod
    def of(cls, settings) -> FormLimits:
        return cls(settings.max_form_fields, settings.max_form_field_bytes, settings.max_form_text_bytes,
                   {"profile": settings.max_profile_bytes})


@dataclass
class ReceivedFile:
    path: Path
    filename: str
    content_type: str | None
    sha256: str
    size_bytes: int


@dataclass
class ReceivedForm:
    """Form fields as text; `files` the first part of each file field, `parts` every part
    in order (a DICOM series arrives as several `file` parts)."""

    fields: dict[str, str] = field(default_factory=dict)
    files: dict[str, ReceivedFile] = field(default_factory=dict)
    parts: dict[str, list[ReceivedFile]] = field(default_factory=dict)

    def cleanup(self) -> None:
        for group in self.parts.values():
            for f in group:
                f.path.unlink(missing_ok=True)


async def receive_multipart(
    content_type: str | None,
    stream: AsyncIterator[bytes],
    *,
    tmp_factory,
    max_bytes: int,
    limits: FormLimits = FormLimits(),
) -> ReceivedForm:
    """Parse a multipart/form-data body from `stream`, writing file parts to temp files."""
    ctype, params = parse_options_header(content_type or "")
    if ctype != b"multipart/form-data" or b"boundary" not in params:
        raise UnsupportedMedia(
            f"expected multipart/form-data with a 'file' part, got {content_type or 'no content type'!r}"
        )
    form = ReceivedForm()
    state: dict = {"headers": {}, "hname": b"", "hval": b"", "name": None, "fh": None, "buf": None, "total": 0,
                   "parts": 0, "text": 0}

    def on_part_begin() -> None:
        state["headers"] = {}
        state["parts"] += 1
        if state["parts"] > limits.fields:
            raise PayloadTooLarge(f"form has more than {limits.fields} parts (MRLAB_MAX_FORM_FIELDS)")

    def on_header_field(data: bytes, start: int, end: int) -> None:
        state["hname"] += data[start:end]

    def on_header_value(data: bytes, start: int, end: int) -> None:
        state["hval"] += data[start:end]

    def on_header_end() -> None:
        state["headers"][state["hname"].decode("latin-1").lower()] = bytes(state["hval"])  # raw: may be UTF-8
        state["hname"], state["hval"] = b"", b""

    def on_headers_finished() -> None:
        disp, dparams = parse_options_header(state["headers"].get("content-disposition", b""))
        name = _text(dparams.get(b"name", b""))
        filename = dparams.get(b"filename")
        state["name"] = name
        if filename is not None or name in FILE_FIELDS:
            if name in form.files and name not in REPEATABLE_FILE_FIELDS:
                raise BadUpload(f"{name} part given twice", field=name)
            path = tmp_factory()
            state["fh"] = open(path, "wb")
            state["hash"] = hashlib.sha256()
            state["size"] = 0
            fname = _text(filename or b"") or name
            ctype_raw = state["headers"].get("content-type")
            state["file"] = (path, Path(fname).name, _text(ctype_raw) if ctype_raw else None)
        else:
            state["buf"] = bytearray()

    def on_part_data(data: bytes, start: int, end: int) -> None:
        chunk = data[start:end]
        state["total"] += len(chunk)
        if state["total"] > max_bytes:
            raise PayloadTooLarge(f"upload exceeds the {max_bytes} byte limit")
        if state["fh"] is not None:
            state["fh"].write(chunk)
            state["hash"].update(chunk)
            state["size"] += len(chunk)
            cap = limits.file_bytes.get(state["name"])
            if cap is not None and state["size"] > cap:
                raise PayloadTooLarge(f"part exceeds its {cap} byte limit", field=state["name"])
        else:
            state["buf"] += chunk
            state["text"] += len(chunk)
            if len(state["buf"]) > limits.field_bytes:
                raise PayloadTooLarge(f"form field exceeds {limits.field_bytes} bytes (MRLAB_MAX_FORM_FIELD_BYTES)",
                                      field=state["name"])
            if state["text"] > limits.text_bytes:
                raise PayloadTooLarge(f"form text fields exceed {limits.text_bytes} bytes together "
                                      "(MRLAB_MAX_FORM_TEXT_BYTES)", field=state["name"])

    def on_part_end() -> None:
        if state["fh"] is not None:
            state["fh"].close()
            path, fname, ctype_ = state["file"]
            received = ReceivedFile(path, fname, ctype_, state["hash"].hexdigest(), state["size"])
            form.files.setdefault(state["name"], received)
            form.parts.setdefault(state["name"], []).append(received)
            state["fh"] = None
        elif state["buf"] is not None:
            form.fields[state["name"]] = state["buf"].decode("utf-8", "replace")
            state["buf"] = None

    parser = MultipartParser(params[b"boundary"], {
        "on_part_begin": on_part_begin,
        "on_header_field": on_header_field,
        "on_header_value": on_header_value,
        "on_header_end": on_header_end,
        "on_headers_finished": on_headers_finished,
        "on_part_data": on_part_data,
        "on_part_end": on_part_end,
    })
    try:
        async for chunk in stream:
            parser.write(chunk)
        parser.finalize()
    except MultipartParseError as exc:
        _abort(state, form)
        raise BadUpload(f"malformed multipart body: {exc}") from None
    except BaseException:
        _abort(state, form)
        raise
    return form


def _text(raw: bytes) -> str:
    """Header bytes as text: UTF-8 (what browsers and curl send) else Latin-1 (RFC 7230)."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _abort(state: dict, form: ReceivedForm) -> None:
    if state.get("fh") is not None:
        state["fh"].close()
        state["file"][0].unlink(missing_ok=True)
    form.cleanup()
