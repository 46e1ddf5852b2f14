"""The demonstrator's files: a recording in the native CSV format and its ground-truth labels
(JSON) beside it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from mjx_imitation.demonstrator.perform import Demonstration
from mjx_imitation.skeleton import JOINT_NAMES


# ----------------------------------------------------------------------------------------------
# Files
# ----------------------------------------------------------------------------------------------


def labels_path(path) -> Path:
    """The ground-truth sidecar of a recording: ``<stem>.labels.json`` next to it."""
    path = Path(path)
    return path.with_name(f"{path.stem}.labels.json")


def _write_native(path: Path, time: np.ndarray, joints: np.ndarray, up) -> None:
    from mjx_imitation.mocap import write_native  # the project's native format writer

    if not isinstance(up, str):
        raise ValueError(
            "the native format records the up axis by name: write a frame='world' demonstration "
            "or one from a level camera (camera_tilt_deg=0)"
        )
    write_native(path, time, joints, up=up)


def _nan_to_none(values) -> list:
    return [None if not np.isfinite(v) else float(v) for v in values]


def write(path, demonstration: Demonstration) -> tuple[Path, Path]:
    """Write a demonstration in the native format and its ground truth next to it.

    Uses :func:`mjx_imitation.mocap.write_native`: ``path`` ending in .npz gives arrays ``time``,
    ``joints`` (and ``up``), .csv the native CSV (header ``time,HIP_CENTER_x,...``, a ``# up:``
    comment: "z" for the world frame, "y" for a level camera). Dropped frames are written as
    all-zero rows, which the reader treats as untracked and drops. The sidecar
    ``<stem>.labels.json`` holds the per-frame ground truth (time, label, period, phase,
    transition, valid, speed; NaN as null) and the segments (motion, start, end, ...).

    Returns:
      (recording path, labels path).
    """
    path = Path(path)
    demo = demonstration
    _write_native(path, demo.time, demo.joints, up=demo.up)
    sidecar = labels_path(path)
    doc = {
        "recording": path.name,
        "rate_hz": demo.rate_hz,
        "seed": demo.seed,
        "noise_m": demo.noise_m,
        "height_m": demo.height_m,
        "frame": demo.frame,
        "up": demo.up,
        "stride_length_m": demo.stride_length_m,
        "joint_names": list(JOINT_NAMES),
        "segments": [
            {
                "motion": s.motion,
                "start": s.start,
                "end": s.end,
                "first_frame": s.first_frame,
                "end_frame": s.end_frame,
                "spec": s.segment.to_json(),
            }
            for s in demo.segments
        ],
        "frames": {
            "time": [float(t) for t in demo.time],
            "label": [str(x) for x in demo.label],
            "period": _nan_to_none(demo.period),
            "phase": _nan_to_none(demo.phase),
            "transition": [bool(x) for x in demo.transition],
            "valid": [bool(x) for x in demo.valid],
            "speed": [float(x) for x in demo.speed],
        },
    }
    with open(sidecar, "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")
    return path, sidecar


def read_labels(path) -> dict[str, Any]:
    """Read a ``.labels.json`` sidecar (or the sidecar of a recording path).

    Returns the JSON document with ``frames`` turned into numpy arrays (null -> NaN).
    """
    path = Path(path)
    if not path.name.endswith(".labels.json"):
        path = labels_path(path)
    with open(path) as f:
        doc = json.load(f)
    frames = doc["frames"]
    for key in ("time", "period", "phase", "speed"):
        frames[key] = np.array([np.nan if v is None else v for v in frames[key]], dtype=float)
    frames["label"] = np.array(frames["label"], dtype=str)
    for key in ("transition", "valid"):
        frames[key] = np.array(frames[key], dtype=bool)
    return doc
