"""Run -> Rerun recording. Every sample stream goes out with columnar `send_columns` on a
`time` duration timeline (seconds since the run's clock epoch), one call per entity; the
3D robot and the XY cursors are decimated (50 Hz by default). A run file is exported block
by block (one minute of log time at a time), so memory stays bounded whatever the run's
length. The stream is passed in: nothing here creates a global recording."""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr

from mrlab import topic_names
from mrlab.kinds import check_kind
from mrlab.readahead import prefetch
from mrlab.replay import columns as C
from mrlab.replay import entities as E
from mrlab.replay.robot3d import arch_points, robot_poses
from mrlab.replay.scanner import ScanFrame, ScanSummaryRow, as_float, results_markdown
from mrlab.replay.series import XYCloud, change_index, decimate_index, nice_ticks, resample
from mrlab.schemas import registry
from mrlab.signals import RunSignals
from mrlab.store.mcap.reader import read_summary
from mrlab.store.runfile import iter_run_blocks, load_run

BLOCK_NS = 60_000_000_000  # one minute of a run file per block: ~60 k rows per entity at 1 kHz


def _blocks(mcap_path) -> Iterable[RunSignals]:
    """The run file's blocks, the next one read (decompressed, decoded) in a worker thread
    while this one is sent: one block more in memory, ~15 % less wall time for a 10-min run."""

    return prefetch(iter_run_blocks(Path(mcap_path), block_ns=BLOCK_NS), depth=1, name="mrlab-rrd-read")


@dataclass(frozen=True)
class ExportOptions:
    """Decimation of the drawn (not plotted) parts: 3D poses and XY cursors per second,
    and the most points of a static XY cloud."""

    pose_rate_hz: float = 50.0
    xy_points: int = 5000


def _scalars(rec, entity: str, time: list[rr.TimeColumn], values: np.ndarray, names: Sequence[str], colors) -> None:
    """One entity, k series: static styling plus one send_columns of the (N, k) block."""
    rec.log(entity, rr.SeriesLines(names=list(names), colors=list(colors)), static=True)
    rec.send_columns(entity, indexes=time, columns=C.scalars(values))
    if len(values) >= 100_000:
        rec.flush()  # a whole in-memory run: hand it to the file sink now (peak RSS 560 instead of 690 MB, 10 min)


class _Exporter:
    """One run's entities under `root`, fed block by block (`feed`), then the parts that
    need the whole run (XY clouds and fits, events, verdicts, scans: `finish`)."""

    def __init__(self, rec: rr.RecordingStream, root: str, label: str, options: ExportOptions,
                 t0_ns: int = 0) -> None:
        self.rec, self.root, self.options = rec, root, options
        self.run = RunSignals(t0_ns=t0_ns)  # a scan run has no sample block: events still need its t0
        self.tag = f"{label} " if label else ""
        self.notes: list[str] = []
        self.p = lambda *parts: E.path(root, *parts)
        self._t_s: dict[str, np.ndarray] = {}
        self._time_cols: dict[int, tuple[np.ndarray, list[rr.TimeColumn]]] = {}
        self._clouds: dict[str, XYCloud] = {}
        self._events: list[dict] = []
        self._arch_drawn = False
        self._pose_counts = [0, 0, 0]  # clipped, posed, non-finite: noted once for the run

    def note(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)

    def feed(self, block: RunSignals) -> None:
        """Send one block's time series; keep what the whole-run parts need."""
        self.run, self._t_s, self._time_cols = block, {}, {}
        pairs = self.positions()
        self.lines_and_needle()
        self.controller()
        self.xy(pairs)
        self.robot()
        self._events.extend(block.events)
        self.rec.flush()  # hand the block to the file sink before the next one is read

    def finish(self, scans: tuple[Sequence[ScanFrame], Sequence[ScanSummaryRow]] = ((), ()),
               extra_events: Sequence[dict] = (), scan_record: dict | None = None) -> None:
        if any(self._pose_counts):
            from mrlab.replay.robot3d import (
                pose_notes,  # deferred: import cycle replay.export -> replay -> replay.export
            )

            for n in pose_notes(*self._pose_counts):
                self.note(n)
        self.xy_panels()
        self.events(self._events + list(extra_events))
        self.scans(*scans, record=scan_record)
        self.flush_notes()

    def time(self, t_s) -> list[rr.TimeColumn]:
        """The time columns of `t_s`: `time` (s since the clock epoch) and, when the run
        has an epoch, `message_log_time` (absolute, the timeline Rerun gives a raw MCAP),
        so this recording lines up with the run's MCAP opened beside it. Built once per
        array (most entities share one time base); the cache holds the array."""
        hit = self._time_cols.get(id(t_s))
        if hit is not None and hit[0] is t_s:
            return hit[1]
        cols = [C.time_column(t_s)]
        if self.run.t0_ns > 0:
            cols.append(C.timestamp_column(t_s, self.run.t0_ns))
        if isinstance(t_s, np.ndarray):
            self._time_cols[id(t_s)] = (t_s, cols)
        return cols

    def sig(self, name: str):
        """(t_s, values) of a signal, None if absent; one t_s array per topic, shared."""
        hit = registry().signals.get(name)
        if hit is None:
            return None
        spec, fld = hit
        frame = self.run.topics.get(spec.topic)
        if frame is None or fld.name not in frame.columns:
            return None
        t = self._t_s.get(spec.topic)
        if t is None:
            t = self._t_s[spec.topic] = (frame.t_ns - self.run.t0_ns) / 1e9
        return t, frame.columns[fld.name]

    # ------------------------------------------------------------------ time series
    def positions(self) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """One entity per axis with a column per source (slave, human and motor master,
        setpoint; mm), on the slave's time base (other sources resampled onto it when
        their times differ). Returns axis -> (t, slave, reference) with the reference =
        human + motor master: the two masters' volumes add in the network (equal piston
        areas assumed); the error series is slave - reference."""
        pairs = {}
        for axis in E.AXES:
            present = [(src, self.sig(src.prefix + axis)) for src in E.SOURCES]
            present = [(src, s) for src, s in present if s is not None]
            if not present:
                continue
            t = present[0][1][0]  # SOURCES lists the slave first
            cols = [resample(st, sv, t) for _, (st, sv) in present]
            _scalars(self.rec, E.position(self.root, axis, ""), self.time(t), np.column_stack(cols) * E.MM,
                     [f"{self.tag}{src.title} {axis} [mm]" for src, _ in present], [src.color for src, _ in present])
            keys = [src.key for src, _ in present]
            masters = [cols[keys.index(k)] for k in ("master", "motor") if k in keys]
            if keys[0] != "slave" or not masters:
                continue
            ref = masters[0] if len(masters) == 1 else masters[0] + masters[1]
            pairs[axis] = (t, cols[0], ref)
        if pairs:  # the slave axes share one topic, so one time base: one entity
            axes = list(pairs)
            t = pairs[axes[0]][0]
            err = np.column_stack([resample(pairs[a][0], pairs[a][1] - pairs[a][2], t) for a in axes]) * E.MM
            _scalars(self.rec, self.p(E.TRANSMISSION_ERROR), self.time(t), err, [f"{self.tag}slave - master {a} [mm]" for a in axes],
                     [(214, 39, 40), (148, 103, 189), (140, 86, 75)][: len(axes)])
        return pairs

    def grouped(self, entity: str, names: Sequence[str], titles: Sequence[str], scale: float, colors) -> bool:
        """Signals of one topic (one time base) as one entity with k columns."""
        present = [(n, t, c) for n, t, c in zip(names, titles, colors) if self.sig(n) is not None]
        if not present:
            return False
        t = self.sig(present[0][0])[0]
        cols = np.column_stack([self.sig(n)[1] for n, _, _ in present]) * scale
        _scalars(self.rec, self.p(entity), self.time(t), cols, [self.tag + x for _, x, _ in present], [c for _, _, c in present])
        return True

    def lines_and_needle(self) -> None:
        self.grouped(E.PRESSURE, ["line1", "line2", "line3"],
                     ["line1 (q1) [kPa]", "line2 (q2) [kPa]", "line3 (z) [kPa]"], E.KPA, E.LINE_COLORS)
        self.grouped(E.PRESSURE_SETPOINT, ["cmd_line1", "cmd_line2", "cmd_line3"],
                     ["setpoint line1 [kPa]", "setpoint line2 [kPa]", "setpoint line3 [kPa]"], E.KPA,
                     [(150, 150, 150)] * 3)
        self.grouped(E.NEEDLE_ANGLE, ["imu_theta", "imu_phi"], ["IMU theta [deg]", "IMU phi [deg]"], E.DEG,
                     [(31, 119, 180), (255, 127, 14)])
        self.grouped(E.NEEDLE_FORCE, ["needle_force"], ["needle force [N]"], 1.0, [(31, 119, 180)])
        self.grouped(E.MASTER_FORCE, ["master_force"], ["master force [N]"], 1.0, [(255, 127, 14)])
        self.grouped(E.NEEDLE_DEFLECTION, ["needle_deflection"], ["needle deflection [mm]"], E.MM, [(148, 103, 189)])

    def controller(self) -> None:
        """Mode, faults, pressure loops and angle feedback as state lanes (changes only)."""
        labels = {
            "ctrl_mode": ("mode", lambda v: E.CTRL_MODES.get(int(v), f"mode {int(v)}")),
            "ctrl_fault": ("fault", lambda v: "ok" if int(v) == 0 else f"fault 0x{int(v):02x}"),
            "ctrl_pressure_loop": ("pressure_loop", lambda v: "position loops" if int(v) == 0 else f"pressure loop 0b{int(v):03b}"),
            "ctrl_angle_feedback": ("angle_feedback", lambda v: "feedback on" if int(v) else "feedback off"),
        }
        for name, (leaf, fmt) in labels.items():
            s = self.sig(name)
            if s is None:
                continue
            t, v = s
            idx = change_index(np.nan_to_num(v, nan=-1.0))
            states = [fmt(x) if x >= 0 else None for x in np.nan_to_num(v[idx], nan=-1.0)]
            self.rec.send_columns(self.p(E.CONTROLLER, leaf), indexes=self.time(t[idx]),
                                  columns=_state_columns(states))

    # ------------------------------------------------------------------ XY panels
    def xy(self, pairs: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]) -> None:
        """Feed master (x) against slave (y) of this block to each panel's cloud."""
        panels = {a: (t, ref * E.MM, s * E.MM) for a, (t, s, ref) in pairs.items()}
        mf, nf = self.sig("master_force"), self.sig("needle_force")
        if mf is not None and nf is not None:
            panels["force"] = (nf[0], resample(mf[0], mf[1], nf[0]), nf[1])
        for name, (t, x, y) in panels.items():
            cloud = self._clouds.setdefault(name, XYCloud(self.options.xy_points, self.options.pose_rate_hz))
            cloud.add(t, x, y)

    def xy_panels(self) -> None:
        """Each panel: the cloud, the 1-1 line, the least-squares fit over the whole run,
        drawn axes and a cursor at the current time. The 2D view's y grows downwards, so y
        is drawn negated and the tick labels carry the true values."""
        for name, cloud in self._clouds.items():
            self._xy_panel(name, cloud)

    def _xy_panel(self, name: str, cloud: XYCloud) -> None:
        xlabel, ylabel, unit = E.XY_PAIRS[name]
        if cloud.n < 2:
            self.note(f"XY {name}: fewer than two samples with both signals")
            return
        rec, xp = self.rec, lambda part: E.xy(self.root, name, part)
        lo, hi = cloud.lo, cloud.hi
        if hi - lo < 1e-9:
            lo, hi = lo - 1.0, hi + 1.0
        pad = 0.05 * (hi - lo)
        lo, hi = lo - pad, hi + pad
        span = hi - lo
        radius = 0.004 * span
        pts = cloud.points()
        rec.log(xp("samples"), rr.Points2D(np.column_stack([pts[:, 0], -pts[:, 1]]), radii=radius,
                                           colors=[(31, 119, 180, 110)]), static=True)
        rec.log(xp("identity"), rr.LineStrips2D([[[lo, -lo], [hi, -hi]]], colors=[(120, 120, 120)],
                                                labels=["1-1"], radii=0.0015 * span), static=True)
        fit = cloud.fit()
        if fit is None:
            self.note(f"XY {name}: the reference does not move, no fit")
        else:
            fx = np.array([lo, hi])
            fy = fit.slope * fx + fit.intercept
            rec.log(xp("fit"), rr.LineStrips2D([np.column_stack([fx, -fy])], colors=[(214, 39, 40)],
                                               labels=[f"slope {fit.slope:.3f}"], radii=0.002 * span), static=True)
            self.note(f"XY {self.tag}{name} ({ylabel} against {xlabel}): {fit.label(unit)}")
        ticks = nice_ticks(lo, hi, target=3)
        tick_len = 0.015 * span
        strips = [[[lo, -lo], [hi, -lo]], [[lo, -lo], [lo, -hi]]]
        strips += [[[v, -lo], [v, -lo + tick_len]] for v in ticks] + [[[lo, -v], [lo - tick_len, -v]] for v in ticks]
        rec.log(xp("axes"), rr.LineStrips2D(strips, colors=[(90, 90, 90)], radii=0.001 * span), static=True)
        labels = [f"{v:g}" for v in ticks] * 2
        pos = [[v, -lo + 3 * tick_len] for v in ticks] + [[lo - 4 * tick_len, -v] for v in ticks]
        rec.log(xp("labels"), rr.Points2D(pos, labels=labels, radii=0.0, show_labels=True,
                                          colors=[(200, 200, 200)]), static=True)
        cur = cloud.cursor()
        rec.send_columns(xp("now"), indexes=self.time(cur[:, 0]), columns=C.points(np.column_stack([cur[:, 1], -cur[:, 2]])))

    # ------------------------------------------------------------------ 3D robot
    def robot(self) -> None:
        q1, q2 = self.sig("slave_q1"), self.sig("slave_q2")
        if q1 is None or q2 is None:
            self.note("3D robot: the run has no slave q1 and q2")
            return
        t = q1[0]
        di = decimate_index(t, self.options.pose_rate_hz)
        z = self.sig("slave_z")
        z_at = None if z is None else resample(z[0], z[1], t[di])
        try:
            poses = robot_poses(t[di], q1[1][di], resample(q2[0], q2[1], t[di]), z_at)
        except ValueError as exc:
            self.note(f"3D robot: {exc}")
            return
        for i, n in enumerate((poses.clipped, poses.links.shape[0], poses.nonfinite)):
            self._pose_counts[i] += n
        rec, rp = self.rec, lambda part: self.p(E.ROBOT, part)
        if not self._arch_drawn:
            rec.log(rp("arch"), rr.LineStrips3D([arch_points()], colors=[(160, 160, 160)], radii=0.002), static=True)
            self._arch_drawn = True
        n, k = poses.links.shape[:2]
        if n == 0:
            return
        tc = self.time(poses.t_s)
        link_cols = C.strips3d(poses.links)
        rec.log(rp("links"), rr.LineStrips3D.from_fields(colors=[(44, 160, 44)] * k, radii=[0.0025] * k), static=True)
        rec.send_columns(rp("links"), indexes=tc, columns=link_cols)
        rec.log(rp("needle"), rr.LineStrips3D.from_fields(colors=[(230, 230, 230)], radii=[0.0012]), static=True)
        rec.send_columns(rp("needle"), indexes=tc, columns=C.strips3d(poses.needle[:, None]))
        rec.log(rp("pivot"), rr.Points3D.from_fields(colors=[(255, 127, 14)], radii=[0.004]), static=True)
        rec.send_columns(rp("pivot"), indexes=tc, columns=C.points(poses.pivot))
        rec.log(rp("tip"), rr.Points3D.from_fields(colors=[(214, 39, 40)], radii=[0.003]), static=True)
        rec.send_columns(rp("tip"), indexes=tc, columns=C.points(poses.tip))
        # labels on their own anchors, the pivot's above it and the tip's below, so the two
        # never overlap (the tip sits at the pivot when the needle is retracted)
        up = np.array([0.0, 0.0, E.LABEL_OFFSET_M])
        for name, pts in (("pivot_label", poses.pivot + up), ("tip_label", poses.tip - up)):
            rec.log(rp(name), rr.Points3D.from_fields(radii=[0.0], labels=[name.split("_")[0]], show_labels=True,
                                                      colors=[(230, 230, 230)]), static=True)
            rec.send_columns(rp(name), indexes=tc, columns=C.points(pts))
        target = _target_m(self.run.metadata)
        if target is not None:
            rec.log(rp("target"), rr.Points3D([target], colors=[(255, 215, 0)], radii=0.005, labels=["target"]), static=True)
        imu_t, imu_p = self.sig("imu_theta"), self.sig("imu_phi")
        if imu_t is not None and imu_p is not None:
            self._angle_error(poses, imu_t, imu_p)

    def _angle_error(self, poses, imu_t, imu_p) -> None:
        """IMU needle angles against the FK angles of the posed slave (C3/C4 error)."""
        fk = np.column_stack([poses.theta_rad, poses.phi_rad]) * E.DEG
        _scalars(self.rec, self.p(E.NEEDLE_ANGLE_FK), self.time(poses.t_s), fk, [f"{self.tag}FK theta [deg]", f"{self.tag}FK phi [deg]"],
                 [(31, 119, 180), (255, 127, 14)])
        meas = np.column_stack([resample(imu_t[0], imu_t[1], poses.t_s), resample(imu_p[0], imu_p[1], poses.t_s)]) * E.DEG
        _scalars(self.rec, self.p(E.ANGLE_ERROR), self.time(poses.t_s), meas - fk,
                 [f"{self.tag}IMU - FK theta [deg]", f"{self.tag}IMU - FK phi [deg]"], [(31, 119, 180), (255, 127, 14)])

    # ------------------------------------------------------------------ events, verdicts
    def events(self, events: Sequence[dict]) -> None:
        t0 = self.run.t0_ns
        ev = sorted((e for e in events if e.get("topic", topic_names.EVENTS) == topic_names.EVENTS), key=lambda e: e["t_ns"])
        if ev:
            level = {"error": "ERROR", "warning": "WARN", "warn": "WARN"}
            texts = [f"[{e.get('kind', '')}] {e.get('source', '')}: {e.get('text', '')}" +
                     (f" ({as_float(e.get('duration_s')):.3g} s)" if as_float(e.get("duration_s")) > 0 else "") for e in ev]
            self.rec.send_columns(self.p(E.EVENTS), indexes=self.time([(e["t_ns"] - t0) / 1e9 for e in ev]),
                                  columns=rr.TextLog.columns(text=texts, level=[level.get(str(e.get("severity", "")).lower(), "INFO") for e in ev]))
        verdicts = [e for e in events if e.get("topic") == topic_names.VALIDATION_VERDICTS]
        if verdicts:
            self.verdicts(verdicts)

    def verdicts(self, verdicts: list[dict]) -> None:
        """Each verdict: a log line at its window start and a state lane (pass, fail,
        inconclusive, not_applicable) over its evidence window, per check."""
        t0 = self.run.t0_ns
        rows: list[tuple[float, str, str]] = []
        lanes: dict[str, list[tuple[float, float, str]]] = {}
        for v in verdicts:
            a, b = as_float(v.get("window_start_s")), as_float(v.get("window_end_s"))
            if not math.isfinite(a):
                a = (v["t_ns"] - t0) / 1e9
            if not math.isfinite(b) or b < a:
                b = a
            status = str(v.get("status", "inconclusive"))
            specs = ",".join(v.get("spec_ids") or [])
            unit = v.get("unit", "")
            val, thr, margin = (as_float(v.get(k)) for k in ("value", "threshold", "margin"))
            text = (f"{status.upper()} {v.get('check_id', '?')} [{specs}] value {val:.4g} {unit} vs {thr:.4g} "
                    f"(margin {margin:.3g}) window {a:.2f}-{b:.2f} s" + (f": {v['reason']}" if v.get("reason") else ""))
            rows.append((a, text, {"pass": "INFO", "fail": "ERROR", "not_applicable": "DEBUG"}.get(status, "WARN")))
            lanes.setdefault(str(v.get("check_id", "unknown")), []).append((a, b, status))
        rows.sort(key=lambda r: r[0])
        self.rec.send_columns(self.p(E.VERDICT_LOG), indexes=self.time([r[0] for r in rows]),
                              columns=rr.TextLog.columns(text=[r[1] for r in rows], level=[r[2] for r in rows]))
        for check, windows in lanes.items():
            entity = self.p(E.VERDICT_WINDOWS, lane_name(check))
            self.rec.log(entity, rr.StateConfiguration(values=list(E.STATUS_COLORS), colors=np.array(list(E.STATUS_COLORS.values()), dtype=np.uint32)), static=True)
            times, states = _lane(windows)
            self.rec.send_columns(entity, indexes=self.time(times), columns=_state_columns(states))

    # ------------------------------------------------------------------ MR images
    def scans(self, frames: Sequence[ScanFrame], summaries: Sequence[ScanSummaryRow], record: dict | None = None) -> None:
        """Each image with the ROIs its SNR was measured in (labelled with their mean and
        SD when the analysis measured that image), the results document beside it, and
        the SNR per summary as points (a scan has one summary: a line would not show)."""
        rec = self.rec
        for f in frames:  # one image entity: scrubbing time shows the image of that instant
            rec.set_time(E.TIMELINE, duration=f.t_s)
            if self.run.t0_ns > 0:
                rec.set_time(E.LOG_TIMELINE, timestamp=np.datetime64(self.run.t0_ns + int(round(f.t_s * 1e9)), "ns"))
            rec.log(self.p(E.SCANNER, "image"), rr.Image(f.pixels))
            rec.log(self.p(E.SCANNER, "frame"), rr.TextLog(f"image {f.label}", level="INFO"))
            r = np.asarray(f.rois, dtype=np.float64).reshape(-1, 4)
            centers = np.column_stack([r[:, 1] + r[:, 3] / 2, r[:, 0] + r[:, 2] / 2])
            labels = f.roi_labels if len(f.roi_labels) == len(r) else [f"ROI {i + 1}" for i in range(len(r))]
            rec.log(self.p(E.SCANNER, "rois"), rr.Boxes2D(centers=centers, half_sizes=r[:, [3, 2]] / 2,
                                                          labels=labels, colors=[(255, 215, 0)]))
            if f.roi_note:
                self.note(f"{f.label}: {f.roi_note}")
        rec.reset_time()
        if record:
            rec.log(self.p(E.SCANNER, "results"), rr.TextDocument(results_markdown(record), media_type="text/markdown"),
                    static=True)
        if summaries:
            t = [s.t_s for s in summaries]
            snr = np.array([[as_float(s.fields.get("snr")), as_float(s.fields.get("snr_normalised"))] for s in summaries])
            entity = self.p(E.SCANNER, "snr")
            rec.log(entity, rr.SeriesPoints(names=[self.tag + "SNR", self.tag + "SNR normalised"],
                                            colors=[(31, 119, 180), (255, 127, 14)], markers=["circle", "diamond"],
                                            marker_sizes=[6.0, 6.0]), static=True)
            rec.send_columns(entity, indexes=self.time(t), columns=C.scalars(snr))
            texts = [f"{s.fields.get('configuration', '?')} ({s.fields.get('method', '?')}): SNR {as_float(s.fields.get('snr')):.1f}, "
                     f"change {as_float(s.fields.get('snr_change_pct')):.2f} %, distortion sagittal "
                     f"{as_float(s.fields.get('distortion_sagittal_pct')):.2f} % axial {as_float(s.fields.get('distortion_axial_pct')):.2f} %"
                     for s in summaries]
            rec.send_columns(self.p(E.SCANNER, "summary"), indexes=self.time(t),
                             columns=rr.TextLog.columns(text=texts, level=["INFO"] * len(texts)))

    def flush_notes(self) -> None:
        if self.notes:
            self.rec.log(self.p(E.NOTES), rr.TextDocument("\n".join(f"- {n}" for n in self.notes), media_type="text/markdown"), static=True)


def lane_name(check_id: str) -> str:
    """A verdict lane's entity name a person reads: `integrity.jitter@/lines/pressure` ->
    `integrity.jitter-on-lines.pressure` (only letters, digits, `.`, `-`, `_`: nothing to
    escape, so Rerun shows it as it is)."""

    name = check_id.replace("@/", "-on-").replace("@", "-on-").replace("/", ".")
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "check"


def _state_columns(states: Sequence[str | None]):
    """StateChange rows; a None row is logged as an empty state batch, which ends the
    lane (Rerun's "null state"; a null string inside a batch fails `rerun rrd verify`)."""
    present = [s for s in states if s is not None]
    return rr.StateChange.columns(state=present).partition([0 if s is None else 1 for s in states])


def _lane(windows: list[tuple[float, float, str]]) -> tuple[list[float], list[str | None]]:
    """State changes of one check's windows: the status at each start, cleared at each
    end unless the next window has begun by then."""
    windows = sorted(windows)
    times: list[float] = []
    states: list[str | None] = []
    for i, (a, b, status) in enumerate(windows):
        times.append(a)
        states.append(status)
        nxt = windows[i + 1][0] if i + 1 < len(windows) else math.inf
        if nxt > b:
            times.append(b)
            states.append(None)
    return times, states


def _target_m(meta: dict) -> list[float] | None:
    """Target point from run metadata `target_m` = 'x,y,z' (m, robot world frame)."""
    raw = meta.get("target_m")
    if not raw:
        return None
    try:
        xyz = [float(v) for v in str(raw).split(",")]
    except ValueError:
        return None
    return xyz if len(xyz) == 3 and all(math.isfinite(v) for v in xyz) else None


def log_run(rec: rr.RecordingStream, run: RunSignals, *, root: str = "", label: str = "",
            scans: tuple[Sequence[ScanFrame], Sequence[ScanSummaryRow]] = ((), ()),
            options: ExportOptions = ExportOptions()) -> list[str]:
    """Send one run's dashboard entities under `root` to `rec`; returns the notes on what
    could not be drawn (also logged as a text document at log/replay)."""
    return log_blocks(rec, [run], root=root, label=label, scans=scans, options=options)


def log_blocks(rec: rr.RecordingStream, blocks: Iterable[RunSignals], *, root: str = "", label: str = "",
               scans: tuple[Sequence[ScanFrame], Sequence[ScanSummaryRow]] = ((), ()),
               options: ExportOptions = ExportOptions(), extra_events: Sequence[dict] = (),
               t0_ns: int | None = None, scan_record: dict | None = None) -> list[str]:
    """`log_run` over a run given as consecutive time blocks (`iter_run_blocks`), holding
    one block at a time. `t0_ns` is the run's clock epoch, for a run with no sample block
    (a scan): its verdicts and events are placed against it (else the blocks' t0)."""
    ex = _Exporter(rec, root, label, options, t0_ns=t0_ns or 0)
    for block in blocks:
        ex.feed(block)
    ex.finish(scans, extra_events, scan_record)
    return ex.notes


def _open(out_path: Path, recording_id: str, blueprint) -> tuple[rr.RecordingStream, Path]:
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(f".{out_path.name}.{os.getpid()}.part")
    rec = rr.RecordingStream(E.APPLICATION_ID, recording_id=recording_id, send_properties=True)
    rec.save(tmp, default_blueprint=blueprint)
    rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # kinematics world: z up
    return rec, tmp


def _close(rec: rr.RecordingStream, tmp: Path, out_path: Path) -> Path:
    rec.flush()
    rec.disconnect()
    os.replace(tmp, out_path)
    return Path(out_path)


def export_rrd(run: RunSignals, out_path, *, kind: str, recording_id: str, blueprint_version: str | None = None,
               scans: tuple[Sequence[ScanFrame], Sequence[ScanSummaryRow]] = ((), ()),
               options: ExportOptions = ExportOptions()) -> Path:
    """Write `run` as an .rrd with the dashboard of `kind` as its default blueprint.
    `blueprint_version` must match `BLUEPRINT_VERSION` (a cache built for another layout
    would open with the wrong views); the file appears atomically at `out_path`."""
    return _export(out_path, kind, recording_id, blueprint_version, run.metadata.get("protocol") or kind,
                   lambda rec: log_run(rec, run, scans=scans, options=options))


def export_run_file(mcap_path, out_path, *, kind: str, recording_id: str, verdicts_path=None,
                    blueprint_version: str | None = None, options: ExportOptions = ExportOptions()) -> Path:
    """`export_rrd` of a run file, read one block at a time (memory bounded by the block,
    not the run), with the verdicts of `verdicts_path` (the validation sidecar) if given."""
    from mrlab.replay.scanner import (  # deferred: import cycle replay.export -> replay -> replay.export
        read_scan_record,
        read_scans,
    )

    meta = read_summary(mcap_path).metadata_dict
    try:
        t0_ns = int(meta.get("clock_epoch_ns", 0))  # the blocks' t0_ns (the reader's rule)
    except ValueError:
        t0_ns = 0  # the block reader refuses the file with the reason
    scans = read_scans(mcap_path, t0_ns)
    record = read_scan_record(mcap_path)
    extra = _sidecar_verdicts(verdicts_path)
    return _export(out_path, kind, recording_id, blueprint_version, meta.get("protocol") or kind,
                   lambda rec: log_blocks(rec, _blocks(mcap_path),
                                          scans=scans, options=options, extra_events=extra, t0_ns=t0_ns,
                                          scan_record=record))


def _sidecar_verdicts(verdicts_path) -> list[dict]:
    """The /validation/verdicts events of a validation sidecar MCAP (none if absent)."""
    if verdicts_path is None or not Path(verdicts_path).is_file():
        return []

    return [e for e in load_run(Path(verdicts_path)).events if e.get("topic") == topic_names.VALIDATION_VERDICTS]


def _export(out_path, kind: str, recording_id: str, blueprint_version: str | None, name: str, send) -> Path:
    from mrlab.replay.blueprints import (  # deferred: import cycle replay.export -> replay -> replay.export
        BLUEPRINT_VERSION,
        blueprint_for,
    )

    check_kind(kind)
    if blueprint_version is not None and blueprint_version != BLUEPRINT_VERSION:
        raise ValueError(f"blueprint_version {blueprint_version!r} is not the current {BLUEPRINT_VERSION!r}")
    if not recording_id:
        raise ValueError("recording_id must be a non-empty string")
    rec, tmp = _open(out_path, recording_id, blueprint_for(kind))
    try:
        rec.send_recording_name(name)
        send(rec)
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        raise
    return _close(rec, tmp, out_path)


def export_comparison(runs: Sequence[tuple], out_path, kind: str, *, recording_id: str | None = None,
                      options: ExportOptions = ExportOptions()) -> Path:
    """Several runs in one recording, each under its label (e.g. 'bench', 'simulation'),
    on one time axis from each run's own t = 0, with the kind's dashboard overlaying them.
    Each run is (label, RunSignals), or (label, MCAP path[, verdicts sidecar]) read block
    by block."""
    from mrlab.replay.blueprints import blueprint_for  # deferred: import cycle replay.export -> replay -> replay.export

    check_kind(kind)
    labels = [r[0] for r in runs]
    if len(runs) < 2:
        raise ValueError(f"runs: a comparison needs at least two runs, got {len(runs)}")
    for lab in labels:
        if not lab or lab != rr.escape_entity_path_part(lab) or lab.startswith("_"):
            raise ValueError(f"runs: label {lab!r} must be a plain entity path part (letters, digits, -, _)")
    if len(set(labels)) != len(labels):
        raise ValueError(f"runs: labels must be distinct, got {labels}")
    rid = recording_id or "compare-" + "-".join(labels)
    rec, tmp = _open(out_path, rid, blueprint_for(kind, roots=labels))
    try:
        rec.send_recording_name(f"{kind}: " + " vs ".join(labels))
        for lab, src, *side in runs:
            if isinstance(src, RunSignals):
                log_run(rec, src, root=lab, label=lab, options=options)
            else:
                log_blocks(rec, _blocks(src), root=lab, label=lab, options=options,
                           extra_events=_sidecar_verdicts(side[0] if side else None))
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        raise
    return _close(rec, tmp, out_path)
