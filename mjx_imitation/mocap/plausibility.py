"""Is this a person on their feet? Frames no standing, walking or bowing person makes.

A recording read with the wrong up axis, the wrong unit or a broken tracker still parses; its
skeleton is then upside down, lying on the floor or shrunk to a point, and the segmentation would
label it anyway with meaningless similarities. Each frame (z up, metres, joints with confidence
> 0 only) is classed as

- collapsed: the tracked joints fit in a box whose diagonal is under ``COLLAPSED_M`` (0.3 m; a
  person, even a child, spans more than a metre: a unit off by 100, or every joint at one point);
- upside down: the torso (HIP_CENTER to SHOULDER_CENTER) points more than 135 degrees away from
  up (a deep bow stays under about 110);
- lying: the joints' vertical extent is under ``LYING_RATIO`` (0.35) of the box's diagonal (a
  standing person about 0.8, a bow 0.7, a person lying down 0.2; an up axis 90 degrees off).

The first that applies counts. The readers keep the counts on every recording and warn when more
than ``WARN_FRACTION`` (5%) of the frames are implausible: of the 25,891 frames of the 124 real
recordings in ``../shared/data/mocap``, 1 is (a tracker glitch, "lying"), so a warning means the
file is read wrongly, not that a person moved unusually. Plain numpy.
"""

from __future__ import annotations

import warnings

import numpy as np

from mjx_imitation.skeleton import JOINT_INDEX

COLLAPSED_M = 0.3
UPSIDE_DOWN_COS = -np.cos(np.radians(45.0))  # torso . up below this: more than 135 deg from up
LYING_RATIO = 0.35
WARN_FRACTION = 0.05


def worth_a_warning(counts: dict[str, int], frames: int) -> bool:
    """More than WARN_FRACTION of ``frames`` implausible."""
    return counts["implausible_frames"] > WARN_FRACTION * frames


# Frames classified at once: a frame's class is its own, and a long recording's temporaries stay
# a few MB.
_BLOCK = 1 << 16


def classify(joints: np.ndarray, confidence: np.ndarray) -> dict[str, np.ndarray]:
    """Per frame masks {"collapsed", "upside_down", "lying"} [T] bool (exclusive, in that order),
    for joints [T, 16, 3] (z up, metres) and confidence [T, 16]."""
    if len(joints) > _BLOCK:
        parts = [classify(joints[a:a + _BLOCK], confidence[a:a + _BLOCK])
                 for a in range(0, len(joints), _BLOCK)]
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    joints = np.asarray(joints, np.float64)
    tracked = np.asarray(confidence) > 0.0
    big = np.where(tracked[..., None], joints, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a frame with no tracked joint: NaN
        lo, hi = np.nanmin(big, axis=1), np.nanmax(big, axis=1)  # [T, 3]
    diag = np.linalg.norm(hi - lo, axis=-1)
    enough = tracked.sum(axis=1) >= 4
    collapsed = enough & (diag < COLLAPSED_M)

    hip, top = JOINT_INDEX["HIP_CENTER"], JOINT_INDEX["SHOULDER_CENTER"]
    torso = joints[:, top] - joints[:, hip]
    length = np.linalg.norm(torso, axis=-1)
    has_torso = tracked[:, hip] & tracked[:, top] & (length > 1e-6)
    cos_up = np.where(has_torso, torso[:, 2] / np.maximum(length, 1e-12), 1.0)
    upside_down = ~collapsed & has_torso & (cos_up < UPSIDE_DOWN_COS)

    height = hi[:, 2] - lo[:, 2]
    lying = ~collapsed & ~upside_down & enough & (height < LYING_RATIO * diag)
    return {"collapsed": collapsed, "upside_down": upside_down, "lying": lying}


def count_implausible(joints: np.ndarray, confidence: np.ndarray) -> dict[str, int]:
    """{"implausible_frames": n, "collapsed": a, "upside_down": b, "lying": c} frame counts."""
    masks = classify(joints, confidence)
    counts = {k: int(v.sum()) for k, v in masks.items()}
    return {"implausible_frames": sum(counts.values()), **counts}


def describe(counts: dict[str, int], frames: int) -> str:
    """"12 of 300 frames ... (upside down 12)" for a warning."""
    parts = [f"{k.replace('_', ' ')} {v}" for k, v in counts.items() if k != "implausible_frames" and v]
    return (f"{counts['implausible_frames']} of {frames} frames are not a person on their feet "
            f"({', '.join(parts)}); check the up axis and the unit")
