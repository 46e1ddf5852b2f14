"""Visualisation with rerun: recordings, their segmentation and the robot, and training runs.

``mjx-imitation view DIR|FILE [FILE ...] [--save OUT.rrd] [--connect [ADDR]] [--serve] [--spawn]``
logs every input, each under its own entity prefix ``/<name>`` (the file's stem or the run
directory's name, made entity-safe), into one rerun recording, sent to every sink asked for.
``mjx-imitation train --rerun SINK`` streams a run while it trains (:mod:`mjx_imitation.viz.live`).
Nothing here needs a display: the viewer is spawned only with ``--spawn`` and only where a display
exists.

rerun is imported only inside the functions of this module and of the ones below (the GPU
machines lack it), so importing :mod:`mjx_imitation.viz` never fails; calling it without rerun
raises a :class:`~mjx_imitation.errors.ConfigError` that says how to install it.

The view is split by concern, each module importing only the ones listed before it:

* :mod:`mjx_imitation.viz.geometry`: the numbers, no rerun (colours, quaternions, the robot's
  geoms, body poses from the MuJoCo C playback, the human's frame);
* :mod:`mjx_imitation.viz.log`: the rerun primitives both logs share (the stream, entity names,
  scalar series, skeletons, the robot's geoms and poses);
* :mod:`mjx_imitation.viz.sinks`: where a recording goes (.rrd, spawned viewer, ``connect``,
  ``serve``), checked before the work, and the stream that writes a .rrd whole
  (:func:`recording`);
* :mod:`mjx_imitation.viz.recording_view`: one recording FILE (:func:`log_recording`; its entity
  layout is in that module's docstring);
* :mod:`mjx_imitation.viz.run_view`: one training run DIR (:func:`log_run`; its entity layout there);
* :mod:`mjx_imitation.viz.blueprint`: the viewer's layout (a run opens on the ``update``
  timeline, the learning curves);
* :mod:`mjx_imitation.viz.live`: a run while it trains, in the layout of :mod:`run_view`
  (:class:`LiveRun`, :func:`live_training`);
* this module: :func:`save` (every input into one recording) and :func:`summarize_rrd` (read a
  .rrd back), and the public names of the modules above, so callers import
  :mod:`mjx_imitation.viz` alone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

from mjx_imitation.errors import ConfigError, InputFileError
# re-exported besides __all__: the defaults and the scale check (cli view), the label runs and the
# quaternion rotation (tests)
from mjx_imitation.viz.blueprint import blueprint as _blueprint
from mjx_imitation.viz.blueprint import run_summary
from mjx_imitation.viz.geometry import (  # noqa: F401
    _quat_rotate, _runs_of, robot_geometry, simulate_poses,
)
from mjx_imitation.viz.live import CHECKPOINT_WALK_TIMELINE, LiveRun, live_training
from mjx_imitation.viz.log import _check_scale, _rr, entity_part
from mjx_imitation.viz.recording_view import (
    DEFAULT_RECORDING_ROBOT_SCALE, DEFAULT_ROBOT_OFFSET_M, RECORDING_TIMELINE, log_recording,
)
from mjx_imitation.viz.run_view import (  # noqa: F401
    DEFAULT_LANE_M, DEFAULT_RUN_ROBOT_SCALE, SIM_TIMELINE, UPDATE_TIMELINE, _curve_name, log_run,
)
from mjx_imitation.viz.sinks import (  # noqa: F401
    DEFAULT_CONNECT_URL, Sinks, Stream, check_sinks, close_stream, connect_url, has_display,
    open_stream, recording, serving_line,
)

__all__ = [
    "Sinks",
    "check_sinks",
    "connect_url",
    "open_stream",
    "close_stream",
    "recording",
    "serving_line",
    "log_recording",
    "log_run",
    "LiveRun",
    "CHECKPOINT_WALK_TIMELINE",
    "live_training",
    "run_summary",
    "save",
    "summarize_rrd",
    "entity_part",
    "has_display",
    "simulate_poses",
    "robot_geometry",
    "DEFAULT_CONNECT_URL",
    "RECORDING_TIMELINE",
    "UPDATE_TIMELINE",
    "SIM_TIMELINE",
]


# ----------------------------------------------------------------------------------------------
# Save, read back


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
         segmentation: Any = None, progress=None, connect: str | None = None, serve: bool = False,
         hold: Callable[[dict], None] | None = None) -> dict:
    """Log recordings and/or run directories into one rerun recording, sent to every sink asked
    for: ``out`` (.rrd), a spawned viewer, a running viewer at ``connect`` (an address as
    :func:`connect_url` takes it; "" is rerun's default), and/or, with ``serve``, a gRPC server
    and a web viewer here. Returns ``{"rrd": out, "spawned": bool, "connected": URL or None,
    "served": {"grpc": URL, "web": URL or None} or None, "inputs": [summary, ...]}``.

    ``out`` is written whole or not at all (:func:`recording`: a temporary beside it, renamed to
    ``out`` once the stream is closed and removed on any error or interrupt). With ``serve``,
    ``hold(served)`` is called once everything is logged, before the stream (and the server) is
    closed: the CLI's waits for Ctrl-C (:func:`mjx_imitation.cli._signals.hold_until_interrupted`), returning normally, so the
    .rrd is kept. ``robot_scale`` None uses 5 for recordings and 1 for runs; ``segmentation`` is
    passed to :func:`log_recording` (None: compute; False: skeleton only).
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
    sinks = check_sinks(out, spawn, connect, serve)
    summaries = []
    repertoire = None
    with recording(sinks) as stream:
        rec = stream.rec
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
        if stream.served is not None and hold is not None:
            rec.flush()
            hold(stream.served)
    return {"rrd": None if out is None else str(out), "spawned": bool(spawn),
            "connected": sinks.connect, "served": stream.served, "inputs": summaries}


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
