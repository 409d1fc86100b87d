"""The run as a Foxglove user downloads it: the run file copied whole (every channel,
attachment and metadata record) with, merged in at their log times, the verdicts of the
validation sidecar on /validation/verdicts and the robot posed by the forward kinematics
(/tf as foxglove.FrameTransforms, /robot/scene as foxglove.SceneUpdate, POSE_RATE_HZ).
Built once per (run file, sidecar, options) and cached; the run file is never changed."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from mrlab import topic_names as T
from mrlab.store.mcap.foxglove import frame_transforms, scene_updates

VIEW_VERSION = "1"
POSE_RATE_HZ = 25.0  # poses per second for Foxglove's 3D panel (each SceneUpdate ~1.5 kB)


def _stat_key(path: Path | None) -> str:
    if path is None or not path.is_file():
        return "-"
    st = path.stat()
    return f"{st.st_size}:{st.st_mtime_ns}"


def view_key(mcap: Path, verdicts_path: Path | None, *, verdicts: bool, robot: bool) -> str:
    """Cache key: the run file, the sidecar (when verdicts are asked for), the options."""
    raw = "|".join([VIEW_VERSION, _stat_key(mcap), _stat_key(verdicts_path) if verdicts else "-", str(verdicts), str(robot)])
    return hashlib.sha256(raw.encode()).hexdigest()[:16]


def cached_view(run_id: str, mcap: Path, cache_dir: Path, *, verdicts_path: Path | None, verdicts: bool, robot: bool) -> Path:
    """The derived file in `cache_dir`, built on a miss (atomically: tmp then rename)."""
    out = Path(cache_dir) / f"{run_id}.{view_key(mcap, verdicts_path, verdicts=verdicts, robot=robot)}.mcap"
    if out.is_file():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.part")
    try:
        write_view(mcap, tmp, verdicts_path=verdicts_path if verdicts else None, robot=robot)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def _poses(mcap: Path, rate_hz: float):
    """(t_ns, RobotPoses) of the slave at `rate_hz`, read one block at a time; None
    when the run has no slave q1 and q2."""
    from mrlab.replay.robot3d import (
        robot_poses,  # deferred: start-up time (issue 19), loads mcap, pyarrow, rerun, scipy only when used
    )
    from mrlab.replay.series import (  # deferred: start-up time (issue 19), loads mcap, pyarrow, rerun, scipy only when used
        decimate_index,
        resample,
    )
    from mrlab.store.mcap.reader import read_summary  # deferred: start-up time (issue 19), loads mcap only when used
    from mrlab.store.runfile import iter_run_blocks  # deferred: start-up time (issue 19), loads mcap only when used

    if T.SLAVE_ACTUATORS not in read_summary(mcap).topics:
        return None
    ts, q1s, q2s, zs = [], [], [], []
    for block in iter_run_blocks(mcap, block_ns=60_000_000_000):
        fr = block.topics.get(T.SLAVE_ACTUATORS)
        if fr is None or "q1_m" not in fr.columns or "q2_m" not in fr.columns or not len(fr):
            continue
        t_s = (fr.t_ns - fr.t_ns[0]) / 1e9
        di = decimate_index(t_s, rate_hz)
        ts.append(fr.t_ns[di])
        q1s.append(fr.columns["q1_m"][di])
        q2s.append(fr.columns["q2_m"][di])
        z = fr.columns.get("z_m")
        zs.append(None if z is None else resample(t_s, z, t_s[di]))
    if not ts:
        return None
    t_ns = np.concatenate(ts)
    z_parts = [z for z in zs if z is not None]
    z_all: np.ndarray | None = np.concatenate(z_parts) if len(z_parts) == len(zs) else None
    poses = robot_poses((t_ns - t_ns[0]) / 1e9, np.concatenate(q1s), np.concatenate(q2s), z_all)
    keep = np.searchsorted((t_ns - t_ns[0]) / 1e9, poses.t_s)  # robot_poses drops non-finite strokes
    return t_ns[np.clip(keep, 0, t_ns.size - 1)], poses


def write_view(mcap: Path, out: Path, *, verdicts_path: Path | None, robot: bool) -> dict[str, int]:
    """Write the derived file to `out`; the messages added per topic."""
    from mrlab.store.mcap.reader import (  # deferred: start-up time (issue 19), loads mcap only when used
        read_raw_messages,
        read_summary,
    )
    from mrlab.store.mcap.transfer import transfer  # deferred: start-up time (issue 19), loads mcap only when used
    from mrlab.store.mcap.writer import RunMcapWriter  # deferred: start-up time (issue 19), loads mcap only when used

    added: dict[str, int] = {}
    with open(out, "wb") as fh:
        w = RunMcapWriter(fh, threads=2)
        if verdicts_path is not None and Path(verdicts_path).is_file() and T.VALIDATION_VERDICTS in read_summary(verdicts_path).topics:
            cid = w.register_topic(T.VALIDATION_VERDICTS)
            for t, data in read_raw_messages(verdicts_path, T.VALIDATION_VERDICTS):
                w.queue_message(cid, t, data)
                added[T.VALIDATION_VERDICTS] = added.get(T.VALIDATION_VERDICTS, 0) + 1
        posed = _poses(Path(mcap), POSE_RATE_HZ) if robot else None
        if posed is not None:
            from mrlab.replay.robot3d import (
                arch_points,  # deferred: start-up time (issue 19), loads mcap, pyarrow, rerun, scipy only when used
            )

            t_ns, p = posed
            direction = p.tip - p.needle[:, 0]
            tf, scene = w.register_topic(T.TF), w.register_topic(T.ROBOT_SCENE)
            for t, data in zip(t_ns.tolist(), frame_transforms(t_ns, p.pivot, p.tip, direction)):
                w.queue_message(tf, t, data)
            for t, data in zip(t_ns.tolist(), scene_updates(t_ns, p.links, p.needle, p.pivot, p.tip, arch_points())):
                w.queue_message(scene, t, data)
            added[T.TF] = added[T.ROBOT_SCENE] = int(t_ns.size)
        transfer(Path(mcap), w, stop_at_error=False)
        w.add_metadata("mrlab.foxglove_view", {"view_version": VIEW_VERSION, "pose_rate_hz": f"{POSE_RATE_HZ:g}",
                                               **{f"added:{k}": str(v) for k, v in added.items()}})
        w.finish()
    return added
