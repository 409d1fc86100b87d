"""The parser entry points the atheris harnesses drive, as the ingest pipeline calls them.

Each target takes the raw bytes of an upload. It returns normally when the bytes became
a run (or would have) and raises `MrlabError` (a 4xx the API turns into problem details)
when they are refused; anything else escaping is a bug. Scratch files live in one
temporary folder per process.
"""

from __future__ import annotations

import io
import tempfile
import warnings
from pathlib import Path

from mrlab.errors import MrlabError

EXPECTED = (MrlabError,)
_TMP = Path(tempfile.mkdtemp(prefix="mrlab-fuzz-"))


def _file(data: bytes, name: str) -> Path:
    p = _TMP / name
    p.write_bytes(data)
    return p


def tabular(data: bytes, name: str = "fuzz.csv") -> None:
    """detect_format, then the tabular parse: header, column map, every block checked."""
    from mrlab.ingest.columns import map_columns
    from mrlab.ingest.sources import TABULAR, detect_format, open_source
    from mrlab.ingest.tabular import TimeBase, iter_frames

    path = _file(data, name)
    fmt = detect_format(path, name)
    if fmt not in TABULAR:
        return
    source = open_source(path, fmt, name)
    maps = map_columns(source.names, file=name)
    for _ in iter_frames(source, maps, file=name, timebase=TimeBase(None, default_epoch_ns=1_700_000_000 * 10**9)):
        pass


# the ROS 2 path's rig profile: fields of every message type of the seed bag
ROS2_PROFILE = b"""[columns]
"/joint_states.position[slave_q1]" = "slave_q1_m"
"/joint_states.position[1]" = "master_q1_m"
"/needle_imu.orientation.w" = "imu_qw"
"/needle_imu.orientation.x" = "imu_qx"
"/needle_imu.orientation.y" = "imu_qy"
"/needle_imu.orientation.z" = "imu_qz"
"/needle_wrench.wrench.force.z" = "needle_force_N"
"/pressures.data[0]" = { signal = "line1", unit = "kPa" }
"""


def mcap(data: bytes, name: str = "fuzz.mcap") -> None:
    """check, recover when corrupt (as ingest with recover=true), then the rewrite (a
    ROS 2 bag: its decode and mapping by a rig profile, as the ingest does)."""
    from mrlab.errors import BadUpload, CorruptMcap
    from mrlab.ingest.columns import Profile
    from mrlab.ingest.ros2 import is_ros2, read_bag
    from mrlab.store.mcap.copy import rewrite
    from mrlab.store.mcap.recover import check, recover
    from mrlab.store.mcap.writer import RunMcapWriter

    src = _file(data, name)
    try:
        check(src)
    except CorruptMcap:
        fixed = _TMP / "recovered.mcap"
        recover(src, fixed)
        src = fixed
    if is_ros2(src):
        read_bag(src, Profile.parse(ROS2_PROFILE, "fuzz.toml"), file=name)
        return
    out = io.BytesIO()
    writer = RunMcapWriter(out)
    report = rewrite(src, writer)
    if report.problems:
        raise BadUpload("; ".join(report.problems), file=name)
    writer.add_metadata("mrlab.run", {"rig": "fuzz"})
    writer.finish()


def dicom(data: bytes, name: str = "fuzz.dcm") -> None:
    """The scan ingest of a baseline upload: DICOM read, series, SNR, geometry, MCAP."""
    from mrlab.ingest.meta import RunMeta
    from mrlab.ingest.scan import write_scan_run

    src = _file(data, name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pydicom warns on every odd header
        write_scan_run(src, name, RunMeta(rig="fuzz", configuration="baseline"), _TMP / "run.mcap.part",
                       catalog=None, store=None)


def run(target, include: list[str], imports: list[str]) -> None:
    """atheris main: import `imports` with the `include` packages instrumented for
    coverage, then fuzz `target`; mrlab's 4xx errors are expected, the rest crash."""
    import importlib
    import sys

    import atheris

    # data tables (pydicom's dictionaries) and mrlab's catalog: slow to instrument, no branches of interest
    exclude = ["pydicom._dicom_dict", "pydicom._private_dict", "pydicom._uid_dict", "pydicom.data",
               "pydicom.examples", "mrlab.store.catalog"]
    with atheris.instrument_imports(include=include, exclude=exclude):
        for mod in imports:
            importlib.import_module(mod)

    from mrlab.api.problem_types import status_of

    def one(data: bytes) -> None:
        try:
            target(data)
        except EXPECTED as exc:
            assert exc.detail, "an mrlab error without a detail"
            status = status_of(exc)
            assert status < 500, f"status {status} for bad input: {exc}"

    atheris.Setup(sys.argv, one)
    atheris.Fuzz()
