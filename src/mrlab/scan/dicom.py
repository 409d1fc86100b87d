"""DICOM edge: read single files, folders and zip archives into `ScanImage`s with pydicom.

Files are recognised by content, not extension (Siemens writes .IMA): the 'DICM' magic at
byte 128, or a forced pydicom parse of a preamble-less file that yields image elements.
Zip members are read and decoded one at a time. Every failure becomes a `BadUpload`
naming the file (or "archive.zip:member") and the reason.
"""

from __future__ import annotations

import io
import math
import os
import struct
import zipfile
import zlib
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, BinaryIO, TypeAlias

import numpy as np
import pydicom
import pydicom.valuerep
from pydicom.errors import BytesLengthException, InvalidDicomError

from mrlab.errors import BadUpload
from mrlab.scan.acquisition import Acquisition
from mrlab.scan.series import ScanImage

DICM_OFFSET = 128
MAX_MEMBER_BYTES = 512 * 1024 * 1024
_SKIP_NAMES = ("__MACOSX/", ".DS_Store", "Thumbs.db")
_MIN_HEAD = 132
_MAX_NS = 1 << 63

# An element's value as pydicom gives it (typed Any there: a str, int, float, MultiValue,
# Sequence or bytes by VR); the helpers below check at run time what they got.
DicomValue: TypeAlias = Any


def is_dicom_bytes(head: bytes) -> bool:
    """True when the first 132 bytes carry the DICOM preamble magic 'DICM'."""
    return len(head) >= _MIN_HEAD and head[DICM_OFFSET:_MIN_HEAD] == b"DICM"


def load_dicom(source: str | os.PathLike[str] | bytes | BinaryIO, *, name: str | None = None,
               require_modality: str | None = "MR", strict: bool = True) -> list[ScanImage]:
    """Every image in a DICOM file, folder (recursive) or zip archive.

    source: a path, the raw bytes of an upload, or a binary file object; `name` labels it
    in errors. With strict=True any non-DICOM file is an error; with strict=False it is
    skipped (hidden files and DICOMDIR-like datasets without pixels are always skipped).
    Raises BadUpload when nothing decodable is found, a pixel block is truncated, or a
    modality differs from `require_modality`.
    """
    images: list[ScanImage] = []
    for label, data in _members(source, name):
        images.extend(_decode(label, data, require_modality, strict))
    if not images:
        raise BadUpload("no DICOM image found in the upload", file=name or _label_of(source))
    return images


def _label_of(source: object) -> str:
    if isinstance(source, (str, os.PathLike)):
        return os.fspath(source)
    return getattr(source, "name", None) or "upload"


def _members(source: str | os.PathLike[str] | bytes | BinaryIO, name: str | None) -> Iterator[tuple[str, bytes | Path]]:
    """(label, bytes or path) for every candidate file; zips are opened member by member."""
    label = name or _label_of(source)
    if isinstance(source, (bytes, bytearray, memoryview)):
        yield from _from_stream(label, io.BytesIO(bytes(source)))
        return
    if not isinstance(source, (str, os.PathLike)):  # a binary file object
        stream = source if source.seekable() else io.BytesIO(source.read())
        yield from _from_stream(label, stream)
        return
    path = Path(source)
    if path.is_dir():
        files = sorted(p for p in path.rglob("*") if p.is_file() and not p.name.startswith("."))
        for p in files:
            yield from _from_path(f"{name or path.name}/{p.relative_to(path)}", p)
        return
    if not path.exists():
        raise BadUpload("no such file or folder", file=label)
    yield from _from_path(label, path)


def _is_zip(head: bytes, stream: BinaryIO) -> bool:
    """A zip, unless the DICOM magic says otherwise (pixel data may hold zip signatures)."""
    if is_dicom_bytes(head):
        return False
    found = zipfile.is_zipfile(stream)
    stream.seek(0)
    return found


def _from_path(label: str, path: Path) -> Iterator[tuple[str, bytes | Path]]:
    with open(path, "rb") as fh:
        if _is_zip(fh.read(_MIN_HEAD), fh):
            yield from _from_zip(label, fh)
            return
    yield label, path


def _from_stream(label: str, stream: BinaryIO) -> Iterator[tuple[str, bytes | Path]]:
    stream.seek(0)
    head = stream.read(_MIN_HEAD)
    stream.seek(0)
    if _is_zip(head, stream):
        yield from _from_zip(label, stream)
        return
    yield label, stream.read()


def _from_zip(label: str, stream: BinaryIO) -> Iterator[tuple[str, bytes]]:
    try:
        zf = zipfile.ZipFile(stream)
    except zipfile.BadZipFile as exc:
        raise BadUpload(f"corrupt zip archive: {exc}", file=label) from exc
    with zf:
        for info in sorted(zf.infolist(), key=lambda i: i.filename):
            if info.is_dir() or any(s in info.filename for s in _SKIP_NAMES) \
                    or Path(info.filename).name.startswith("."):
                continue
            where = f"{label}:{info.filename}"
            if info.file_size > MAX_MEMBER_BYTES:
                raise BadUpload(f"member is {info.file_size} bytes, above the {MAX_MEMBER_BYTES} byte limit",
                                file=where)
            try:
                with zf.open(info) as fh:
                    data = fh.read(MAX_MEMBER_BYTES + 1)
            except (zipfile.BadZipFile, zlib.error, OSError, EOFError, NotImplementedError) as exc:
                # CRC error, corrupt or truncated member, unsupported compression
                raise BadUpload(f"cannot read zip member: {exc}", file=where) from exc
            if len(data) > MAX_MEMBER_BYTES:  # the header's size was a lie (zip bomb)
                raise BadUpload(f"member inflates past the {MAX_MEMBER_BYTES} byte limit", file=where)
            yield where, data


DEFLATED_UID = b"1.2.840.10008.1.2.1.99"  # Deflated Explicit VR Little Endian
_INFLATE_STEP = 1024 * 1024


def _check_deflated(label: str, data: bytes | Path, limit: int | None = None) -> None:
    """Refuse a deflated-transfer-syntax body that inflates past `limit` bytes, inflating
    it in bounded steps: pydicom inflates the whole body at once, so a few KB of zeros
    could claim gigabytes of memory before any other bound is met."""
    if isinstance(data, Path):
        with open(data, "rb") as fh:
            head = fh.read(_MIN_HEAD + 12)
    else:
        head = data[:_MIN_HEAD + 12]
    # File meta group: (0002,0000) UL group length right after the magic, explicit VR LE.
    if not is_dicom_bytes(head) or len(head) < _MIN_HEAD + 12 or head[_MIN_HEAD:_MIN_HEAD + 6] != b"\x02\x00\x00\x00UL":
        return
    meta_end = _MIN_HEAD + 12 + struct.unpack("<I", head[_MIN_HEAD + 8:_MIN_HEAD + 12])[0]
    if isinstance(data, Path):
        with open(data, "rb") as fh:
            meta = fh.read(meta_end)
    else:
        meta = data[:meta_end]
    if DEFLATED_UID not in meta:
        return
    limit = MAX_MEMBER_BYTES if limit is None else limit
    inflater = zlib.decompressobj(-zlib.MAX_WBITS)
    inflated = 0
    body: BinaryIO = open(data, "rb") if isinstance(data, Path) else io.BytesIO(data)
    with body:
        body.seek(meta_end)
        while chunk := body.read(_INFLATE_STEP):
            buf = chunk
            while buf:
                try:
                    out = inflater.decompress(buf, _INFLATE_STEP)
                except zlib.error:
                    return  # not a deflate stream: pydicom's own parse names the error
                inflated += len(out)
                if inflated > limit:
                    raise BadUpload(f"deflated DICOM body inflates past the {limit} byte limit",
                                    file=label, field="TransferSyntaxUID")
                buf = inflater.unconsumed_tail
            if inflater.eof:
                return


def _read_dataset(label: str, data: bytes | Path) -> pydicom.Dataset | None:
    """Parse one candidate; None when it is not DICOM."""
    if isinstance(data, Path):
        with open(data, "rb") as fh:
            head = fh.read(_MIN_HEAD)
    else:
        head = data[:_MIN_HEAD]
    _check_deflated(label, data)
    src = data if isinstance(data, Path) else io.BytesIO(data)
    try:
        if is_dicom_bytes(head):
            return pydicom.dcmread(src)
        ds = pydicom.dcmread(src, force=True)
        # A forced parse of arbitrary bytes "succeeds" with junk tags: accept it only when
        # the expected image-level elements are present.
        if "SOPClassUID" in ds or ("Modality" in ds and "PixelData" in ds):
            return ds
        return None
    except (InvalidDicomError, EOFError, OSError, ValueError, KeyError, TypeError, OverflowError,
            zlib.error) as exc:  # zlib.error: a deflated transfer syntax over a body that is not
        if is_dicom_bytes(head):
            raise BadUpload(f"DICOM header cannot be parsed: {exc}", file=label) from exc
        return None


# What pydicom raises on corrupt content while parsing lazily-read elements.
_PARSE_ERRORS = (NotImplementedError, ValueError, TypeError, KeyError, IndexError, AttributeError,
                 OverflowError, UnicodeError, struct.error, EOFError, OSError, BytesLengthException,
                 InvalidDicomError, zlib.error)


def _decode(label: str, data: bytes | Path, require_modality: str | None, strict: bool) -> list[ScanImage]:
    """One file's images; corrupt content anywhere in it becomes a BadUpload naming it."""
    try:
        return _decode_dataset(label, data, require_modality, strict)
    except BadUpload:
        raise
    except _PARSE_ERRORS as exc:
        raise BadUpload(f"DICOM content cannot be parsed: {type(exc).__name__}: {exc}", file=label) from exc


def _decode_dataset(label: str, data: bytes | Path, require_modality: str | None, strict: bool) -> list[ScanImage]:
    ds = _read_dataset(label, data)
    if ds is None:
        if strict:
            raise BadUpload("not a DICOM file (no 'DICM' magic at byte 128 and no DICOM image "
                            "elements when parsed without it)", file=label)
        return []
    if "PixelData" not in ds and "FloatPixelData" not in ds and "DoubleFloatPixelData" not in ds:
        if strict and "Rows" in ds and "Columns" in ds:  # an image header whose pixels never came
            raise BadUpload(f"truncated before its pixel data: the header describes a {ds.get('Rows')} x "
                            f"{ds.get('Columns')} image but the file ends first", file=label, field="PixelData")
        return []  # DICOMDIR, structured reports, presentation states: nothing to measure
    modality = str(ds.get("Modality", "")).strip()
    if require_modality is not None and modality.upper() != require_modality.upper():
        raise BadUpload(f"modality is {modality or 'missing'!r}, {require_modality} images are required",
                        file=label, field="Modality")
    _check_pixel_bytes(label, ds)
    try:
        arr = ds.pixel_array
    except ValueError as exc:
        msg = str(exc)
        reason = ("truncated pixel data: " if "less than expected" in msg else "pixel data cannot be decoded: ")
        raise BadUpload(reason + msg.split(" - ")[0], file=label, field="PixelData") from exc
    except (NotImplementedError, RuntimeError, AttributeError, TypeError) as exc:
        tsuid = getattr(getattr(ds, "file_meta", None), "TransferSyntaxUID", "unknown")
        raise BadUpload(f"pixel data cannot be decoded (transfer syntax {tsuid}): {exc}",
                        file=label, field="PixelData") from exc
    if int(ds.get("SamplesPerPixel", 1)) != 1:
        raise BadUpload("colour images are not MR magnitude images", file=label, field="SamplesPerPixel")
    frames = arr if arr.ndim == 3 else arr[None]
    if frames.dtype.byteorder == ">":
        frames = frames.astype(frames.dtype.newbyteorder("="))
    protocol = acquisition_from_dataset(ds)
    iop = _floats(header_value(ds, "ImageOrientationPatient"), 6)
    ipp = _floats(ds.get("ImagePositionPatient"), 3)
    acquired = acquisition_ns(ds)
    out = []
    for k, frame in enumerate(frames):
        pos = ipp
        if len(frames) > 1 or ipp is None:
            pos = _frame_position(ds, k) or ipp
        slope, intercept = rescale_of(ds, k)
        out.append(ScanImage(
            pixels=np.ascontiguousarray(frame), acquisition=protocol,
            source=label if len(frames) == 1 else f"{label}#frame{k + 1}",
            series_uid=str(ds.get("SeriesInstanceUID", "") or f"unknown-series:{label}"),
            study_uid=str(ds.get("StudyInstanceUID", "")),
            sop_uid=str(ds.get("SOPInstanceUID", "")),
            series_number=_int(ds.get("SeriesNumber")),
            instance_number=(_int(ds.get("InstanceNumber")) or 0) * max(len(frames), 1) + k if len(frames) > 1
            else _int(ds.get("InstanceNumber")),
            description=str(ds.get("SeriesDescription", "")),
            orientation_cosines=tuple(iop) if iop else (),
            rescale_slope=slope, rescale_intercept=intercept,
            position_m=(pos[0] * 1e-3, pos[1] * 1e-3, pos[2] * 1e-3) if pos else None,
            acquired_ns=acquired,
            acquisition_number=_int(ds.get("AcquisitionNumber")),
        ))
    return out


def _check_pixel_bytes(label: str, ds: pydicom.Dataset) -> None:
    """Refuse a header whose pixels would decode past MAX_MEMBER_BYTES, before decoding
    (a compressed frame of a few bytes can claim 65535 x 65535 x 1000 pixels)."""
    dims = [max(1, _int(ds.get(k)) or 1) for k in ("Rows", "Columns", "NumberOfFrames", "SamplesPerPixel")]
    nbytes = math.prod(dims) * max(1, -(-(_int(ds.get("BitsAllocated")) or 16) // 8))
    if nbytes > MAX_MEMBER_BYTES:
        raise BadUpload(f"the header describes {nbytes} bytes of pixels ({' x '.join(map(str, dims))}), above the "
                        f"{MAX_MEMBER_BYTES} byte limit", file=label, field="PixelData")


def rescale_of(ds: pydicom.Dataset, frame: int = 0) -> tuple[float, float]:
    """(RescaleSlope, RescaleIntercept) of one frame: top level, else the frame's (or the
    shared) Pixel Value Transformation Sequence of an Enhanced MR file; (1, 0) when absent.

    Pixels are kept as stored (as hazen reads them); the pair is carried beside them so the
    rescaled (physical) values can be derived: value = stored x slope + intercept.
    """
    slope, intercept = ds.get("RescaleSlope"), ds.get("RescaleIntercept")
    if slope is None and intercept is None:
        groups = []
        seq = ds.get("PerFrameFunctionalGroupsSequence")
        if seq and frame < len(seq):
            groups.append(seq[frame])
        groups.append(_shared_group(ds))
        for g in groups:
            slope = _nested(g, "PixelValueTransformationSequence", "RescaleSlope")
            intercept = _nested(g, "PixelValueTransformationSequence", "RescaleIntercept")
            if slope is not None or intercept is not None:
                break
    s, i = _float(slope, 1.0), _float(intercept, 0.0)
    return (s if math.isfinite(s) and s != 0 else 1.0), (i if math.isfinite(i) else 0.0)


def acquisition_from_dataset(ds: pydicom.Dataset) -> Acquisition:
    """The protocol fields in SI; absent numeric fields become NaN (checked later, never guessed).

    Enhanced MR files keep spacing, thickness, TR, TE, flip, bandwidth and averages in the
    functional groups (first frame, then shared), where they are looked up as hazen does.
    """
    spacing = _floats(header_value(ds, "PixelSpacing"), 2)
    if spacing and not all(x > 0 for x in spacing):
        spacing = None  # a zero or negative spacing is as good as none
    iop = _floats(header_value(ds, "ImageOrientationPatient"), 6)
    te = header_value(ds, "EchoTime")
    return Acquisition(
        modality=str(ds.get("Modality", "")).strip(),
        manufacturer=str(ds.get("Manufacturer", "")).strip(),
        model=str(ds.get("ManufacturerModelName", "")).strip(),
        field_strength_t=_float(ds.get("MagneticFieldStrength")),
        scanning_sequence=_strings(ds.get("ScanningSequence")),
        sequence_variant=_strings(ds.get("SequenceVariant")),
        tr_s=_float(header_value(ds, "RepetitionTime")) * 1e-3,
        te_s=_float(te if te is not None else header_value(ds, "EffectiveEchoTime")) * 1e-3,
        flip_rad=math.radians(_float(header_value(ds, "FlipAngle"))),
        rows=int(ds.get("Rows", 0)),
        cols=int(ds.get("Columns", 0)),
        pixel_spacing_m=(spacing[0] * 1e-3, spacing[1] * 1e-3) if spacing else (math.nan, math.nan),
        slice_thickness_m=_float(header_value(ds, "SliceThickness")) * 1e-3,
        bandwidth_hz_per_px=_float(header_value(ds, "PixelBandwidth")),
        nsa=_float(header_value(ds, "NumberOfAverages")),
        orientation=orientation_name(iop),
        receive_coil=str(header_value(ds, "ReceiveCoilName") or "").strip(),
        station=str(ds.get("StationName", "")).strip(),
    )


def header_value(ds: pydicom.Dataset, keyword: str, frame: int = 0) -> DicomValue:
    """A top-level element, else the same keyword one sequence down in the frame's
    per-frame functional group, else in the shared group (Enhanced MR); None if absent."""
    v = ds.get(keyword)
    if v not in (None, ""):
        return v
    groups = []
    per = ds.get("PerFrameFunctionalGroupsSequence")
    if per and frame < len(per):
        groups.append(per[frame])
    shared = _shared_group(ds)
    if shared is not None:
        groups.append(shared)
    for g in groups:
        for elem in g:
            if elem.VR == "SQ" and elem.value:
                v = elem.value[0].get(keyword)
                if v not in (None, ""):
                    return v
    return None


def acquisition_ns(ds: pydicom.Dataset) -> int | None:
    """Acquisition (else content, else series) date-time as Unix ns; None when absent or
    outside what a log time holds (before 1970, after 2262).

    DICOM times are the scanner's local time: TimezoneOffsetFromUTC is applied when
    present, otherwise the time is taken as UTC.
    """
    text = str(ds.get("AcquisitionDateTime", "") or "").strip()
    if not text:
        for d, t in (("AcquisitionDate", "AcquisitionTime"), ("ContentDate", "ContentTime"),
                     ("SeriesDate", "SeriesTime")):
            date, time_ = str(ds.get(d, "") or "").strip(), str(ds.get(t, "") or "").strip()
            if date:
                text = date + time_
                break
    if not text:
        return None
    offset = str(ds.get("TimezoneOffsetFromUTC", "") or "").strip()
    if offset and not any(c in text[8:] for c in "+-"):
        text += offset
    try:
        dt = pydicom.valuerep.DT(text)
    except (ValueError, TypeError):
        return None
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=UTC)
    delta = -(datetime(1970, 1, 1, tzinfo=UTC) - dt)  # (typeshed types DT - datetime as DT - DT only)
    ns = (delta.days * 86400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1000
    return ns if 0 <= ns < _MAX_NS else None  # a log time: 1970 to 2262 (int64 ns)


def orientation_name(iop: list[float] | None) -> str:
    """'transverse', 'sagittal', 'coronal' from the slice normal, 'oblique' if none dominates."""
    if not iop:
        return "unknown"
    c = np.asarray(iop)
    normal = np.abs(np.cross(c[:3], c[3:]))
    k = int(np.argmax(normal))
    if normal[k] < 0.8:
        return "oblique"
    return ("sagittal", "coronal", "transverse")[k]


def _shared_group(ds: pydicom.Dataset) -> pydicom.Dataset | None:
    seq = ds.get("SharedFunctionalGroupsSequence")
    return seq[0] if seq else None


def _nested(group: pydicom.Dataset | None, seq_name: str, attr: str) -> DicomValue:
    if group is None or seq_name not in group or not group[seq_name].value:
        return None
    return group[seq_name].value[0].get(attr)


def _frame_position(ds: pydicom.Dataset, k: int) -> list[float] | None:
    seq = ds.get("PerFrameFunctionalGroupsSequence")
    if not seq or k >= len(seq):
        return None
    return _floats(_nested(seq[k], "PlanePositionSequence", "ImagePositionPatient"), 3)


def _float(v: DicomValue, default: float = math.nan) -> float:
    if v is None or v == "":
        return default
    try:
        return float(v)
    except (TypeError, ValueError):
        return default


def _int(v: DicomValue) -> int | None:
    try:
        return int(v) if v not in (None, "") else None
    except (TypeError, ValueError):
        return None


def _floats(v: DicomValue, n: int) -> list[float] | None:
    if v is None:
        return None
    try:
        vals = [float(x) for x in v]
    except (TypeError, ValueError):
        return None
    return vals if len(vals) == n and all(math.isfinite(x) for x in vals) else None


def _strings(v: DicomValue) -> tuple[str, ...]:
    if v is None:
        return ()
    if isinstance(v, str):
        return tuple(s for s in v.split("\\") if s)
    return tuple(str(s) for s in v)
