"""The rerun layer that the recording and run logs share: rerun's import, the stream to log to,
entity-path names, the robot-scale check, and what both send (scalar series on a timeline, a
16-joint skeleton, the robot's MJCF geoms and its body poses per step).

rerun is imported only inside these functions (the GPU machines lack it), so importing this module
never fails; calling it without rerun raises a :class:`~mjx_imitation.errors.ConfigError` that says
how to install it.
"""

from __future__ import annotations

import math
import re

import numpy as np

from mjx_imitation import skeleton
from mjx_imitation.errors import ConfigError
from mjx_imitation.viz.geometry import _quat_rotate, _xyzw


# ----------------------------------------------------------------------------------------------
# rerun import and the stream


def _rr():
    try:
        import rerun as rr
    except ImportError:
        raise ConfigError(
            "the view command needs rerun-sdk: pip install 'mjx-imitation[viz]' (rerun-sdk>=0.24)"
        ) from None
    return rr


def _stream(rec):
    if rec is not None:
        return rec
    rr = _rr()
    rec = rr.get_global_data_recording()
    if rec is None:
        raise ConfigError("viz: pass rec= (viz.open_stream(...)) or call rr.init(...) first")
    return rec


def entity_part(text: str) -> str:
    """A string made safe as one entity path part (letters, digits, '_', '-', '.')."""
    out = re.sub(r"[^A-Za-z0-9_.\-]+", "_", str(text)).strip("_")
    return out or "_"


def _check_scale(scale) -> None:
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
        raise ConfigError(f"view: --robot-scale must be a positive number, got {scale!r}")


# ----------------------------------------------------------------------------------------------
# Scalars and timelines


def _send_scalars(rec, path: str, timeline: str, t, values, *, sequence: bool = False) -> None:
    rr = _rr()
    t = np.asarray(t)
    idx = (rr.TimeColumn(timeline, sequence=t.astype(np.int64)) if sequence
           else rr.TimeColumn(timeline, duration=t.astype(np.float64)))
    rec.send_columns(path, indexes=[idx],
                     columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64)))


def _duration_col(timeline: str, t):
    return _rr().TimeColumn(timeline, duration=np.asarray(t, np.float64))


# ----------------------------------------------------------------------------------------------
# Skeletons and the robot


def _send_skeleton(rec, root: str, idx, joints) -> None:
    rr = _rr()
    joints = np.asarray(joints, np.float64)
    n = len(joints)
    rec.send_columns(f"{root}/joints", indexes=idx,
                     columns=rr.Points3D.columns(positions=joints.reshape(-1, 3))
                     .partition(np.full(n, skeleton.NUM_JOINTS)))
    a = joints[:, np.asarray(skeleton.LINK_FROM)]
    b = joints[:, np.asarray(skeleton.LINK_TO)]
    strips = np.stack([a, b], axis=2).reshape(-1, 2, 3)  # [n * 11, 2, 3]
    rec.send_columns(f"{root}/links", indexes=idx,
                     columns=rr.LineStrips3D.columns(strips=list(strips))
                     .partition(np.full(n, skeleton.NUM_LINKS)))


def _geom_archetype(geom: dict):
    rr = _rr()
    size, pos, quat = geom["size"], geom["pos"], geom["quat"]
    color = [tuple(int(round(255 * c)) for c in geom["rgba"])]
    q = [_xyzw(quat)]
    if geom["kind"] == "box":
        return rr.Boxes3D(half_sizes=[size[:3]], centers=[pos], quaternions=q, colors=color,
                          fill_mode="solid")
    if geom["kind"] == "sphere":
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], centers=[pos], quaternions=q,
                               colors=color, fill_mode="solid")
    if geom["kind"] == "ellipsoid":
        return rr.Ellipsoids3D(half_sizes=[size[:3]], centers=[pos], quaternions=q, colors=color,
                               fill_mode="solid")
    if geom["kind"] == "capsule":
        # MuJoCo: centred on pos along the local z axis, half-length size[1]; rerun: from the
        # translation along +z for `length`.
        half = size[1]
        start = pos - _quat_rotate(quat, [0.0, 0.0, half])
        return rr.Capsules3D(lengths=[2 * half], radii=[size[0]], translations=[start],
                             quaternions=q, colors=color)
    if geom["kind"] == "cylinder":
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], centers=[pos],
                              quaternions=q, colors=color, fill_mode="solid")
    raise ValueError(geom["kind"])


def _log_robot_static(rec, root: str, model, geometry: list[dict]) -> None:
    rr = _rr()
    for g in geometry:
        rec.log(f"{root}/bodies/{entity_part(g['body'])}/{entity_part(g['name'])}",
                _geom_archetype(g), static=True)
    rec.log(f"{root}/skeleton/joints",
            rr.Points3D.from_fields(radii=[0.005], colors=[(255, 60, 60)]), static=True)
    rec.log(f"{root}/skeleton/links",
            rr.LineStrips3D.from_fields(radii=[0.0025], colors=[(255, 60, 60)]), static=True)


def _log_robot_poses(rec, root: str, model, t_abs, sim: dict, timeline: str,
                     sequence: bool = False) -> None:
    """Per-step body transforms and site skeleton under ``root`` at absolute times ``t_abs``
    (seconds; or sequence numbers on a sequence timeline)."""
    rr = _rr()
    idx = [rr.TimeColumn(timeline, sequence=np.asarray(t_abs, np.int64)) if sequence
           else _duration_col(timeline, t_abs)]
    for b in range(1, model.nbody):
        rec.send_columns(
            f"{root}/bodies/{entity_part(model.body(b).name)}", indexes=idx,
            columns=rr.Transform3D.columns(translation=sim["xpos"][:, b],
                                           quaternion=_xyzw(sim["xquat"][:, b])),
        )
    _send_skeleton(rec, f"{root}/skeleton", idx, sim["sites"])
