"""MR images in replay: RawImage decoding, hazen SNR ROIs on a phantom, and the images
reaching the .rrd (and Rerun's own MCAP loader, through the Foxglove schema)."""

from __future__ import annotations

import numpy as np
import pytest

from mrlab.replay import export_rrd
from mrlab.replay.scanner import decode_raw_image, read_scans, snr_rois
from mrlab.scan.summary import raw_image_fields
from mrlab.signals import RunSignals
from tests.replay.replay_helpers import T0_NS, rrd_column, rrd_rows, write_run_mcap


def phantom(n: int = 256, radius: int = 90, seed: int = 0) -> np.ndarray:
    """A uniform disc (signal 1000) centred at (128, 120) on noise (sd 20)."""
    rng = np.random.default_rng(seed)
    r, c = np.mgrid[:n, :n]
    img = np.where((r - 128) ** 2 + (c - 120) ** 2 < radius**2, 1000.0, 0.0) + rng.normal(0, 20, (n, n))
    return np.clip(img, 0, 65535).astype(np.uint16)


@pytest.mark.parametrize("pixels", [phantom(64, 20), np.linspace(-1, 1, 12, dtype=np.float32).reshape(3, 4)])
def test_raw_image_round_trip(pixels):
    f = raw_image_fields(pixels)
    out = decode_raw_image(f["width"], f["height"], f["encoding"], f["step"], f["data"])
    np.testing.assert_array_equal(out, pixels)


def test_raw_image_with_row_padding():
    px = np.arange(12, dtype=np.uint8).reshape(3, 4)
    padded = np.zeros((3, 6), dtype=np.uint8)
    padded[:, :4] = px
    np.testing.assert_array_equal(decode_raw_image(4, 3, "mono8", 6, padded.tobytes()), px)


@pytest.mark.parametrize(
    "args, match",
    [
        ((4, 3, "rgb8", 12, b"\0" * 36), "encoding"),
        ((0, 3, "mono8", 4, b"\0" * 12), "width and height"),
        ((4, 3, "mono16", 4, b"\0" * 24), "step"),
        ((4, 3, "mono8", 4, b"\0" * 5), "data has 5 bytes"),
    ],
)
def test_raw_image_refuses_bad_fields(args, match):
    with pytest.raises(ValueError, match=match):
        decode_raw_image(*args)


def test_rois_sit_on_the_phantom():
    rois, note = snr_rois(phantom())
    assert note == "" and len(rois) == 5  # hazen: centre + 4 at (+-40, +-40) px, 20x20 px
    centre = rois[0]
    # phantom centre (128, 120): the ROI centre within 2 px (threshold and truncation)
    assert abs(centre[0] + centre[2] / 2 - 128) <= 2 and abs(centre[1] + centre[3] / 2 - 120) <= 2
    assert all(h == 20 and w == 20 for _, _, h, w in rois)


def test_no_phantom_gives_no_rois_and_a_reason():
    rois, note = snr_rois(np.zeros((64, 64), dtype=np.uint16))
    assert rois == [] and note.startswith("no SNR ROIs")


@pytest.fixture
def scan_mcap(tmp_path):
    run = RunSignals(t0_ns=T0_NS, metadata={"kind": "mr_scan", "clock_epoch_ns": str(T0_NS)})
    images = [(1.0, phantom(seed=1), "baseline"), (5.0, phantom(seed=2), "in_bore"), (9.0, np.zeros((64, 64), np.uint16), "blank")]
    return write_run_mcap(tmp_path / "scan.mcap", run, images=images)


def test_scan_images_reach_the_rrd_with_rois(scan_mcap, tmp_path):
    frames, summaries = read_scans(scan_mcap, T0_NS)
    assert [f.label for f in frames] == ["baseline", "in_bore", "blank"] and summaries == []
    run = RunSignals(t0_ns=T0_NS)
    out = export_rrd(run, tmp_path / "scan.rrd", kind="mr_scan", recording_id="scan", scans=(frames, summaries))
    temporal, _ = rrd_rows(out)
    assert temporal["/scanner/image"] == 3 and temporal["/scanner/rois"] == 3
    t, sizes = rrd_column(out, "/scanner/rois", "Boxes2D:half_sizes")
    np.testing.assert_allclose(t, [1.0, 5.0, 9.0])
    assert [len(s) for s in sizes] == [5, 5, 0]  # the blank frame clears the ROIs


def test_rerun_loads_the_scan_mcap_images_natively(scan_mcap):
    from rerun.chunk import McapReader

    names = set()
    for ch in McapReader(str(scan_mcap)).stream():
        if ch.entity_path == "/scanner/image" and not ch.is_static:
            names |= set(ch.to_record_batch().schema.names)
    assert any(n.startswith("Image:") for n in names), names  # foxglove.RawImage -> rr.Image
