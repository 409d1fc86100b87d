"""A deflated-transfer-syntax DICOM is inflated in bounded steps: a small file claiming
more than the member limit is refused naming TransferSyntaxUID, with bounded memory."""

from __future__ import annotations

import io
import resource
import time
import zlib

import pydicom
import pytest
from pydicom.dataset import FileMetaDataset
from pydicom.uid import DeflatedExplicitVRLittleEndian, MRImageStorage, generate_uid

import mrlab.scan.dicom as dicom
from mrlab.errors import BadUpload


def _meta_bytes() -> bytes:
    """Preamble, magic and a file meta group naming the deflated transfer syntax."""
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = MRImageStorage
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = DeflatedExplicitVRLittleEndian
    buf = io.BytesIO()
    buf.write(b"\0" * 128 + b"DICM")
    pydicom.filewriter.write_file_meta_info(buf, meta, enforce_standard=True)
    return buf.getvalue()


def _deflated_zeros(n_bytes: int) -> bytes:
    z = zlib.compressobj(9, zlib.DEFLATED, -zlib.MAX_WBITS)
    block = b"\0" * (1 << 20)
    out = [z.compress(block) for _ in range(n_bytes >> 20)]
    return b"".join(out) + z.flush()


def test_deflate_bomb_refused_before_pydicom_inflates_it(monkeypatch):
    monkeypatch.setattr(dicom, "MAX_MEMBER_BYTES", 32 * 1024 * 1024)
    data = _meta_bytes() + _deflated_zeros(256 * 1024 * 1024)
    assert len(data) < 1024 * 1024  # a few hundred KB claiming 256 MiB
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    cpu0 = time.process_time()  # CPU, not wall: a loaded machine must not fail the bound
    with pytest.raises(BadUpload) as ei:
        dicom.load_dicom(data, name="bomb.dcm")
    assert time.process_time() - cpu0 < 5.0
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0 < 64 * 1024  # KiB: far below 256 MiB
    problem = ei.value
    assert "inflates past" in str(problem) and "TransferSyntaxUID" in repr(problem.__dict__)


def test_small_deflated_body_is_left_to_the_parser(tmp_path):
    """Within the limit the check lets the parse go on (it fails here on a body of zeros,
    which is no dataset, with pydicom's own reason, not with the bound)."""
    path = tmp_path / "small.dcm"
    path.write_bytes(_meta_bytes() + _deflated_zeros(2 * 1024 * 1024))
    dicom._check_deflated("small.dcm", path)  # no exception: under the bound
    dicom._check_deflated("small.dcm", path.read_bytes())
    with pytest.raises(BadUpload) as ei:
        dicom._check_deflated("small.dcm", path, limit=1024 * 1024)
    assert "1048576 byte limit" in str(ei.value)
