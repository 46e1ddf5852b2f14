"""What the demonstrator performs: a script of motion segments, with the default script and a walk
whose speed changes."""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from mjx_imitation.demonstrator.motions import MOTIONS


# ----------------------------------------------------------------------------------------------
# Script
# ----------------------------------------------------------------------------------------------

PeriodSpec = float | Sequence[tuple[float, float]] | Callable[[np.ndarray], np.ndarray] | None


@dataclasses.dataclass(frozen=True)
class Segment:
    """One motion of a script.

    Attributes:
      motion: the name of a motion registered in :data:`MOTIONS`.
      duration: seconds (> 0). The blend into this motion takes the first ``transition_s`` of it.
      period: periodic motions only (walk, wave_*): the cycle period in seconds, as a number; or a
        schedule of ``(t, period)`` knots, t in seconds from the segment's start, interpolated
        linearly and held constant outside the knots (a step is two knots close together); or a
        callable mapping segment times [N] (s) to periods [N] (s). None: the motion's default
        (``Motion.period_s``). The phase is the integral of 1/period, so a changing period
        keeps the motion smooth and the ground truth exact.
      heading_deg: where the body faces/walks during this segment (degrees, counter-clockwise
        from world +y); None: the ``heading_deg`` given to :func:`demonstrate`.
      params: motion options, see ``Motion.params`` (bow: depth_deg, bow_s; wave:
        amplitude_deg).
    """

    motion: str
    duration: float
    period: PeriodSpec = None
    heading_deg: float | None = None
    params: Mapping[str, float] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if self.motion not in MOTIONS:
            raise ValueError(f"unknown motion {self.motion!r}; expected one of {MOTIONS.names()}")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"{self.motion}: duration must be > 0 s, got {self.duration}")
        if self.period is not None and not MOTIONS[self.motion].periodic:
            raise ValueError(f"{self.motion} is not periodic and takes no period")
        if self.period is not None and not callable(self.period):
            if np.ndim(self.period) == 0:
                if not float(self.period) > 0:
                    raise ValueError(f"{self.motion}: period must be > 0 s, got {self.period}")
            else:
                knots = np.asarray(self.period, dtype=float)
                if knots.ndim != 2 or knots.shape[1] != 2 or len(knots) == 0:
                    raise ValueError(f"{self.motion}: period schedule must be (t, period) pairs")
                if np.any(np.diff(knots[:, 0]) < 0) or np.any(knots[:, 1] <= 0):
                    raise ValueError(
                        f"{self.motion}: schedule times must not decrease and periods must be > 0"
                    )
        unknown = set(self.params) - set(MOTIONS[self.motion].params)
        if unknown:
            raise ValueError(f"{self.motion}: unknown params {sorted(unknown)}")

    @property
    def periodic(self) -> bool:
        return MOTIONS[self.motion].periodic

    def param(self, name: str) -> float:
        return float(self.params.get(name, MOTIONS[self.motion].params[name]))

    def period_at(self, tau) -> np.ndarray:
        """Cycle period (s) at segment times ``tau`` (s); NaN for a non-periodic motion."""
        tau = np.asarray(tau, dtype=float)
        if not self.periodic:
            return np.full(tau.shape, np.nan)
        spec = self.period if self.period is not None else MOTIONS[self.motion].period_s
        if callable(spec):
            out = np.broadcast_to(np.asarray(spec(tau), dtype=float), tau.shape).copy()
            if np.any(~(out > 0)):
                raise ValueError(f"{self.motion}: period callable returned a non-positive period")
            return out
        if np.ndim(spec) == 0:
            return np.full(tau.shape, float(spec))
        knots = np.asarray(spec, dtype=float)
        return np.interp(tau, knots[:, 0], knots[:, 1])

    def to_json(self) -> dict[str, Any]:
        if callable(self.period):
            period: Any = "callable"
        elif self.period is None or np.ndim(self.period) == 0:
            period = None if self.period is None else float(self.period)
        else:
            period = [[float(a), float(b)] for a, b in self.period]
        return {
            "motion": self.motion,
            "duration": float(self.duration),
            "period": period,
            "heading_deg": self.heading_deg,
            "params": {k: float(v) for k, v in self.params.items()},
        }


@dataclasses.dataclass(frozen=True)
class SegmentSpan:
    """Where a segment of the script landed: [start, end) in seconds, and its frames [i0, i1)."""

    motion: str
    start: float
    end: float
    first_frame: int
    end_frame: int
    segment: Segment


def default_script() -> list[Segment]:
    """stand -> wave_right -> walk (10 s) -> bow -> wave_left -> stand (27.5 s in all)."""
    return [
        Segment("stand", 3.0),
        Segment("wave_right", 4.0, period=0.7),
        Segment("walk", 10.0, period=1.1),
        Segment("bow", 3.5),
        Segment("wave_left", 4.0, period=0.6),
        Segment("stand", 3.0),
    ]


def speed_change_walk_script(
    periods: Sequence[float] = (0.8, 1.0, 1.3),
    step_s: float = 10.0,
    ramp_s: float = 1.0,
) -> list[Segment]:
    """A walk whose speed changes every ``step_s`` (paper Fig. 9 style; 30 s by default).

    One walk segment whose cycle period starts at ``periods[0]`` (fast) and changes to each next
    value at every multiple of ``step_s``, over a linear ramp of ``ramp_s`` centred on the change.
    Pass increasing periods to slow down (the default) or decreasing ones to speed up. The stride
    length stays the same, so the walking speed is stride / period.
    """
    periods = [float(p) for p in periods]
    if not periods or min(periods) <= 0:
        raise ValueError("periods must be positive")
    if not (step_s > 0 and 0 <= ramp_s < step_s):
        raise ValueError("need step_s > 0 and 0 <= ramp_s < step_s")
    knots = [(0.0, periods[0])]
    for k in range(1, len(periods)):
        t = k * step_s
        knots.append((t - 0.5 * ramp_s, periods[k - 1]))
        knots.append((t + 0.5 * ramp_s, periods[k]))
    return [Segment("walk", step_s * len(periods), period=tuple(knots))]
