"""Images of an upload into the series the analysis expects, as a radiographer sends them:
duplicates dropped with a warning naming both files, and a series that holds the same
slices more than once split into its repeated acquisitions (the subtraction pair).

Pure (works on `mrlab.scan.ScanImage`s). A repeat is recognised by slice position; the
acquisitions are told apart by AcquisitionNumber when the images carry it, else by
acquisition time, then instance number, then file name."""

from __future__ import annotations

import hashlib
import math
from collections import defaultdict
from collections.abc import Iterable, Sequence

import numpy as np

from mrlab.scan.series import ScanImage, ScanSeries, group_series

_POS_DECIMALS = 6  # slice positions equal to 1 um are one slice


def drop_duplicates(images: Iterable[ScanImage]) -> tuple[list[ScanImage], list[str]]:
    """(unique images in order, one warning per dropped duplicate).

    A duplicate has the SOPInstanceUID (and instance number: frames of one multi-frame
    file share the UID) of an earlier image, or the very same pixels at the same slice
    position in the same series. Two copies of one image would give a subtraction noise
    of zero, so the copy is dropped and named, never silently analysed."""
    by_uid: dict[tuple[str, int | None], ScanImage] = {}
    by_pixels: dict[tuple, ScanImage] = {}
    keep: list[ScanImage] = []
    warnings: list[str] = []
    for im in images:
        uid_key = (im.sop_uid, im.instance_number)
        px = np.ascontiguousarray(im.pixels)
        px_key = (im.series_uid, _pos_key(im), px.shape, px.dtype.str, hashlib.sha256(px.tobytes()).hexdigest())
        first = by_uid.get(uid_key) if im.sop_uid else None
        why = f"same SOPInstanceUID {im.sop_uid}"
        if first is None:
            first, why = by_pixels.get(px_key), "identical pixels at the same slice position"
        if first is not None:
            warnings.append(f"{im.source} duplicates {first.source} ({why}): analysed once")
            continue
        if im.sop_uid:
            by_uid[uid_key] = im
        by_pixels[px_key] = im
        keep.append(im)
    return keep, warnings


def _pos_key(im: ScanImage) -> float | None:
    loc = im.slice_location_m()
    return None if math.isnan(loc) else round(loc, _POS_DECIMALS)


def _acq_order(im: ScanImage) -> tuple:
    acq = getattr(im, "acquisition_number", None)
    return (acq is None, acq if acq is not None else 0,
            im.acquired_ns is None, im.acquired_ns or 0, im.instance_number or 0, im.source)


def split_acquisitions(s: ScanSeries) -> list[ScanSeries]:
    """The series as it is, or its k repeated acquisitions when every slice position
    occurs k > 1 times (each acquisition a ScanSeries with the same UID and protocol)."""
    by_pos: dict[float | None, list[ScanImage]] = defaultdict(list)
    for im in s.images:
        by_pos[_pos_key(im)].append(im)
    counts = {len(v) for v in by_pos.values()}
    if len(counts) != 1 or (k := counts.pop()) < 2 or None in by_pos and len(by_pos) > 1:
        return [s]
    for v in by_pos.values():
        v.sort(key=_acq_order)
    positions = sorted(by_pos, key=lambda p: (p is None, p or 0.0))
    out = []
    for j in range(k):
        ims = tuple(by_pos[p][j] for p in positions)
        acq = getattr(ims[0], "acquisition_number", None)
        label = f"acquisition {acq}" if acq is not None else f"repeat {j + 1} of {k}"
        out.append(ScanSeries(s.series_uid, s.study_uid, s.series_number,
                              f"{s.description} ({label})".strip(), s.acquisition, ims))
    return out


def arrange(images: Sequence[ScanImage]) -> tuple[list[ScanSeries], list[str], list[str]]:
    """(series, warnings, notes): deduplicated images grouped into series (group_series:
    SeriesInstanceUID, sorted by SeriesNumber), each split into its repeated acquisitions."""
    unique, warnings = drop_duplicates(images)
    out: list[ScanSeries] = []
    notes: list[str] = []
    for s in group_series(unique):
        parts = split_acquisitions(s)
        if len(parts) > 1:
            notes.append(f"series #{s.series_number} {s.description!r} holds {len(parts)} acquisitions of "
                            f"{len(parts[0].images)} slice(s): analysed as repeated acquisitions")
        out.extend(parts)
    return out, warnings, notes
