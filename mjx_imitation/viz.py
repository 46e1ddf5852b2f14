"""Visualisation with rerun: recordings, their segmentation and the robot, and training runs.

``mjx-imitation view DIR|FILE [FILE ...] --save OUT.rrd [--spawn]`` writes one rerun recording
(``.rrd``) holding every input under its own entity prefix ``/<name>`` (the file's stem or the
run directory's name, made entity-safe). Nothing here needs a display: the viewer is spawned only
with ``--spawn`` and only where a display exists.

rerun is imported only inside the functions of this module and of the ones below (the GPU
machines lack it), so importing :mod:`mjx_imitation.viz` never fails; calling it without rerun
raises a :class:`~mjx_imitation.errors.ConfigError` that says how to install it.

The view is split by concern, each module importing only the ones listed before it:

* :mod:`mjx_imitation.viz_geometry`: the numbers, no rerun (colours, quaternions, the robot's
  geoms, body poses from the MuJoCo C playback, the human's frame);
* :mod:`mjx_imitation.viz_log`: the rerun primitives both logs share (the stream, entity names,
  scalar series, skeletons, the robot's geoms and poses);
* :mod:`mjx_imitation.viz_recording`: one recording FILE (:func:`log_recording`; its entity
  layout is in that module's docstring);
* :mod:`mjx_imitation.viz_run`: one training run DIR (:func:`log_run`; its entity layout there);
* this module: the sinks (:func:`open_stream`, :func:`close_stream`), the blueprint, :func:`save`
  (every input into one .rrd) and :func:`summarize_rrd` (read one back), and the public names of
  the modules above, so callers import :mod:`mjx_imitation.viz` alone.

The blueprint opens a run on the ``update`` timeline (the learning curves).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any, Sequence

from mjx_imitation.errors import ConfigError, InputFileError
# re-exported besides __all__: the defaults and the scale check (cli view), the label runs and the
# quaternion rotation (tests)
from mjx_imitation.viz_geometry import (  # noqa: F401
    _quat_rotate, _runs_of, robot_geometry, simulate_poses,
)
from mjx_imitation.viz_log import _check_scale, _rr, entity_part
from mjx_imitation.viz_recording import (
    DEFAULT_RECORDING_ROBOT_SCALE, DEFAULT_ROBOT_OFFSET_M, RECORDING_TIMELINE, log_recording,
)
from mjx_imitation.viz_run import (  # noqa: F401
    DEFAULT_LANE_M, DEFAULT_RUN_ROBOT_SCALE, SIM_TIMELINE, UPDATE_TIMELINE, _curve_name, log_run,
)

__all__ = [
    "open_stream",
    "close_stream",
    "log_recording",
    "log_run",
    "save",
    "summarize_rrd",
    "entity_part",
    "has_display",
    "simulate_poses",
    "robot_geometry",
    "RECORDING_TIMELINE",
    "UPDATE_TIMELINE",
    "SIM_TIMELINE",
]


# ----------------------------------------------------------------------------------------------
# Sinks: the .rrd file and the viewer


def has_display() -> bool:
    """Whether a viewer window could open here (X11/Wayland on Linux; assumed elsewhere)."""
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def _check_sinks(save: str | Path | None, spawn: bool) -> Path | None:
    """Refuse what :func:`open_stream` cannot open: no sink at all, ``spawn`` without a display, a
    ``save`` that is not a .rrd file name or is a directory (ConfigError). Returns ``save`` as a
    Path (None stays None)."""
    if save is None and not spawn:
        raise ConfigError("view: give --save FILE.rrd (or --spawn to open the viewer on a display)")
    if spawn and not has_display():
        raise ConfigError("view: --spawn needs a display (no DISPLAY or WAYLAND_DISPLAY here); "
                          "use --save FILE.rrd and open it with `rerun FILE.rrd` elsewhere")
    if save is None:
        return None
    save = Path(save)
    if save.suffix.lower() != ".rrd":
        raise ConfigError(f"view: --save expects a .rrd file name, got {str(save)!r}")
    if save.is_dir():
        raise ConfigError(f"view: --save {save} is a directory")
    return save


def open_stream(save: str | Path | None = None, spawn: bool = False,
                application_id: str = "mjx_imitation"):
    """A new :class:`rerun.RecordingStream` writing to ``save`` (.rrd) and/or a spawned viewer.

    rerun writes ``save`` as it logs (:func:`save` writes a temporary beside its output instead).
    Raises ConfigError when neither is asked for, or when ``spawn`` is asked without a display.
    """
    rr = _rr()
    save = _check_sinks(save, spawn)
    if save is not None:
        save.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(application_id)
    sinks = []
    if spawn:
        try:
            rec.spawn(connect=False)
        except Exception as err:  # no viewer executable, port in use, ...
            raise ConfigError(f"view: could not spawn the rerun viewer: {err}") from None
        sinks.append(rr.GrpcSink())
    if save is not None:
        sinks.append(rr.FileSink(str(save)))
    rec.set_sinks(*sinks)
    return rec


def close_stream(rec) -> None:
    """Flush everything logged and close the stream's sinks (the .rrd is complete after this)."""
    rec.flush()
    rec.disconnect()


# ----------------------------------------------------------------------------------------------
# Blueprint, save, read back


def _blueprint(summaries: list[dict]):
    import rerun.blueprint as rrb

    tabs = []
    for s in summaries:
        root = s["entity"]
        if s["kind"] == "recording":
            side = [rrb.StateTimelineView(origin=f"{root}/segmentation/label", name="label")]
            if "truth" in s:
                side.append(rrb.StateTimelineView(origin=f"{root}/truth/label", name="true label"))
            side += [
                rrb.TimeSeriesView(origin=f"{root}/segmentation/similarity", name="S per module"),
                rrb.TimeSeriesView(origin=root, name="period (s)",
                                   contents=[f"+ {root}/segmentation/period",
                                             f"+ {root}/truth/period"]),
                rrb.TimeSeriesView(origin=root, name="phase",
                                   contents=[f"+ {root}/segmentation/phase",
                                             f"+ {root}/truth/phase"]),
                rrb.TextLogView(origin=root, name="segments",
                                contents=[f"+ {root}/segmentation/segments",
                                          f"+ {root}/robot/motion"]),
            ]
            tab = rrb.Horizontal(
                rrb.Spatial3DView(origin=root, name="human and robot",
                                  contents=[f"+ {root}/human/**", f"+ {root}/robot/**"]),
                rrb.Vertical(*side), column_shares=[3, 2], name=root.strip("/"))
        else:
            curves = [rrb.TimeSeriesView(origin=f"{root}/curves/{key}", name=_curve_name(key))
                      for key in s["curves"]]
            tab = rrb.Horizontal(
                rrb.Grid(*curves, name="learning curves (timeline update)"),
                rrb.Vertical(rrb.Spatial3DView(origin=f"{root}/walks",
                                               name="best walks (walk on timeline sim_time)"),
                             rrb.TimeSeriesView(origin=f"{root}/walks",
                                                name="replayed distance (m, timeline sim_time)"),
                             row_shares=[3, 1]),
                column_shares=[1, 1], name=root.strip("/"))
        tabs.append(tab)
    # The viewer opens on the first input's own timeline: a run on its learning curves.
    first = summaries[0] if summaries else {"kind": "recording"}
    timeline = UPDATE_TIMELINE if first["kind"] == "run" else RECORDING_TIMELINE
    return rrb.Blueprint(rrb.Tabs(*tabs) if len(tabs) > 1 else tabs[0],
                         rrb.TimePanel(timeline=timeline), collapse_panels=False)


def _unique_names(paths: Sequence[Path]) -> list[str]:
    names, seen = [], {}
    for p in paths:
        base = entity_part(p.resolve().name if p.is_dir() else p.stem)
        k = seen.get(base, 0)
        seen[base] = k + 1
        names.append(base if k == 0 else f"{base}_{k + 1}")
    return names


def save(inputs, out: str | Path | None = None, *, spawn: bool = False, blueprint: bool = True,
         format: str = "auto", robot: bool = True, robot_scale: float | None = None,
         robot_offset_m: float = DEFAULT_ROBOT_OFFSET_M, seconds: float | None = None,
         segmentation: Any = None, progress=None) -> dict:
    """Log recordings and/or run directories into one rerun recording: ``out`` (.rrd) and/or a
    spawned viewer. Returns ``{"rrd": out, "spawned": bool, "inputs": [summary, ...]}``.

    ``out`` is written whole or not at all: rerun writes into a temporary .rrd beside it, renamed
    to ``out`` once the stream is closed and removed on any error or interrupt, so no partial
    recording is left under that name. ``robot_scale`` None uses 5 for recordings and 1 for runs;
    ``segmentation`` is passed to :func:`log_recording` (None: compute; False: skeleton only).
    """
    if isinstance(inputs, (str, Path)):
        inputs = [inputs]
    paths = [Path(p) for p in inputs]
    if not paths:
        raise ConfigError("view: nothing to show (give recordings or a run directory)")
    for p in paths:
        if not p.exists():
            raise InputFileError(p, "no such file or directory")
        if p.is_dir():
            from mjx_imitation import rundir

            if not (p / rundir.METRICS_FILE).exists():
                raise rundir.RunDirError(p, f"not a training run directory (no {rundir.METRICS_FILE})")
            rundir.read_metrics(p)  # malformed: fail before the .rrd is opened
    if robot_scale is not None:
        _check_scale(robot_scale)
    if segmentation not in (None, False) and sum(not p.is_dir() for p in paths) > 1:
        raise ConfigError("viz.save: a precomputed segmentation fits one recording, not several")
    _rr()  # as open_stream: a missing rerun-sdk is said before the outputs are checked
    final = _check_sinks(out, spawn)
    partial = None if final is None else final.with_name(f".{final.stem}.{os.getpid()}.partial.rrd")
    summaries = []
    repertoire = None
    try:
        rec = open_stream(partial, spawn)
        try:
            for p, name in zip(paths, _unique_names(paths)):
                if progress:
                    progress(f"logging {p}")
                if p.is_dir():
                    scale = DEFAULT_RUN_ROBOT_SCALE if robot_scale is None else robot_scale
                    s = log_run(p, rec, name=name, robot=robot, seconds=seconds, robot_scale=scale)
                else:
                    seg = segmentation
                    if seg is None and repertoire is None:
                        from mjx_imitation import segmentation as seg_lib

                        repertoire = seg_lib.build_repertoire()
                    scale = DEFAULT_RECORDING_ROBOT_SCALE if robot_scale is None else robot_scale
                    s = log_recording(
                        p, rec, name=name, format=format, segmentation=seg, repertoire=repertoire,
                        robot=robot, robot_offset_m=robot_offset_m, robot_scale=scale)
                summaries.append(s)
            if blueprint:
                rec.send_blueprint(_blueprint(summaries))
        finally:
            close_stream(rec)
        if partial is not None:
            os.replace(partial, final)  # the recording is complete: under its name at last
    except BaseException:
        if partial is not None:
            partial.unlink(missing_ok=True)
        raise
    return {"rrd": None if out is None else str(out), "spawned": bool(spawn), "inputs": summaries}


def _index_values(col) -> list:
    """A timeline column as Python numbers: seconds (float) for durations and timestamps,
    integers for sequences."""
    import pyarrow as pa

    if pa.types.is_duration(col.type) or pa.types.is_timestamp(col.type):
        unit = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}[col.type.unit]
        ints = col.cast(pa.int64()).to_numpy(zero_copy_only=False)
        return [round(float(v) * unit, 9) for v in ints]
    return [int(v) for v in col.to_numpy(zero_copy_only=False)]


def summarize_rrd(path) -> dict[str, dict]:
    """Read a saved .rrd back with rerun's own reader: per entity path, what was logged.

    Returns {entity: {"rows": temporal rows, "static": bool (has static data), "timelines":
    sorted names, "components": sorted names, "times": {timeline: sorted unique values (seconds for
    durations)},
    "instances": {component: [instances per temporal row]}}}. Also lists the blueprint stores
    under the key ``"__blueprints__"`` ({"count": n}).
    """
    _rr()
    from rerun.chunk import RrdReader

    reader = RrdReader(str(path))
    out: dict[str, dict] = {}
    for chunk in reader.stream().to_chunks():
        ent = chunk.entity_path
        e = out.setdefault(ent, {"rows": 0, "static": False, "timelines": set(),
                                 "components": set(), "times": {}, "instances": {}})
        batch = chunk.to_record_batch()
        tl = [n for n in chunk.timeline_names]
        comps = [n for n in batch.schema.names
                 if n not in tl and not n.startswith("rerun.controls")]
        e["components"].update(comps)
        if chunk.is_static:
            e["static"] = True
            continue
        e["rows"] += chunk.num_rows
        e["timelines"].update(tl)
        for name in tl:
            e["times"].setdefault(name, set()).update(_index_values(batch.column(name)))
        for c in comps:
            col = batch.column(c)
            e["instances"].setdefault(c, []).extend(
                0 if v is None else len(v) for v in col.to_pylist())
    for e in out.values():
        e["timelines"] = sorted(e["timelines"])
        e["components"] = sorted(e["components"])
        e["times"] = {k: sorted(v) for k, v in e["times"].items()}
    out["__blueprints__"] = {"count": len(reader.blueprints())}
    return out
