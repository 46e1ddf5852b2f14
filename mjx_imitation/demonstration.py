"""The demonstrated walking cycle that biases learning (paper Sec. 4.2 and 5.2).

A human recording is segmented (``segmentation``); its longest walking segment gives the period
tau_m (Eq. 3) and the phase alpha_m against the robot's walk (Eq. 4). The human link postures of
that segment are then folded onto ONE robot cycle: a human frame at time t (seconds after the
segment's first analysed frame t0) lies at robot phase

    phi_r = (t - t0) / tau_m + alpha_m / P     (mod 1)

(robot time = (t - t0) P / tau_m + alpha_m, the Eq. 4 warp), and the frames falling into each of
C phase bins are averaged and renormalised. The result, ``cycle[C, 11, 3]``, is the human posture
the robot should show at each phase of its own cycle; S_m of a trial is Eq. 2 between the robot's
link postures and this cycle read at the robot's phase (:func:`target_sequence`).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from mjx_imitation import engine_mujoco, robot, rollout, viapoints
from mjx_imitation.errors import ConfigError

PHASE_BINS = 60


@dataclasses.dataclass(frozen=True)
class WalkDemonstration:
    """One demonstrated walking cycle in robot-phase coordinates.

    cycle: [C, 11, 3] unit link postures, bin c covering robot phase [c/C, (c+1)/C).
    period_s: tau_m, the human walking period (s).
    phase_frac: alpha_m / P, the robot phase matched to the segment's first analysed frame.
    robot_period_s: P, the robot walk's cycle (s).
    source: the recording's path; start_s, end_s: the walking segment (file clock).
    """

    cycle: np.ndarray
    period_s: float
    phase_frac: float
    robot_period_s: float
    source: str
    start_s: float
    end_s: float

    def save(self, path) -> None:
        np.savez(
            path, cycle=self.cycle, period_s=self.period_s, phase_frac=self.phase_frac,
            robot_period_s=self.robot_period_s, source=self.source, start_s=self.start_s,
            end_s=self.end_s,
        )

    @classmethod
    def load(cls, path) -> "WalkDemonstration":
        with np.load(path) as z:
            return cls(
                cycle=np.asarray(z["cycle"], np.float32), period_s=float(z["period_s"]),
                phase_frac=float(z["phase_frac"]), robot_period_s=float(z["robot_period_s"]),
                source=str(z["source"]), start_s=float(z["start_s"]), end_s=float(z["end_s"]),
            )

    def summary(self) -> dict:
        return {
            "source": self.source, "start_s": self.start_s, "end_s": self.end_s,
            "period_s": self.period_s, "phase_frac": self.phase_frac,
            "robot_period_s": self.robot_period_s,
        }


def robot_cycle(walk: viapoints.ViaPointSet, physics: robot.PhysicsConfig | None = None,
                bins: int = PHASE_BINS, settle_cycles: int = 2) -> np.ndarray:
    """The robot walk's link postures over one cycle [bins, 11, 3], played in MuJoCo C.

    The cycle after ``settle_cycles`` cycles is used, so the start-up transient is left out.
    """
    physics = physics or robot.PhysicsConfig()
    model = robot.load_model(physics)
    period = float(walk.period) - float(walk.times[0])
    spec = rollout.RolloutSpec.from_seconds((settle_cycles + 1) * period, physics)
    traj = engine_mujoco.play_mujoco(model, walk, spec)
    t = (np.arange(spec.num_control_steps) + 1) * spec.control_dt
    keep = t > settle_cycles * period
    return fold(traj["link_postures"][keep], (t[keep] / period) % 1.0, bins)


def fold(phi: np.ndarray, phase: np.ndarray, bins: int) -> np.ndarray:
    """Average unit vectors [T, N, 3] into phase bins [bins, N, 3] (renormalised).

    An empty bin takes the mean of its nearest non-empty neighbours on the circle.
    """
    idx = np.floor(np.asarray(phase) * bins).astype(int) % bins
    sums = np.zeros((bins,) + phi.shape[1:])
    np.add.at(sums, idx, phi)
    counts = np.bincount(idx, minlength=bins)
    if counts.sum() == 0:
        raise ConfigError("demo: no frames to fold into a walking cycle")
    for b in np.flatnonzero(counts == 0):
        for d in range(1, bins):
            left, right = (b - d) % bins, (b + d) % bins
            if counts[left] or counts[right]:
                sums[b] = sums[left] / max(counts[left], 1) + sums[right] / max(counts[right], 1)
                break
    norm = np.linalg.norm(sums, axis=-1, keepdims=True)
    return (sums / np.maximum(norm, 1e-9)).astype(np.float32)


def from_recording(recording, walk: viapoints.ViaPointSet, physics: robot.PhysicsConfig | None = None,
                   segmentation_config=None, repertoire=None) -> WalkDemonstration:
    """Segment a recording, take its longest walking segment, and fold it onto the robot cycle.

    ``repertoire``: the segmentation repertoire (``segmentation.build_repertoire()``), for a caller
    that holds one; None builds one for this call.
    """
    from mjx_imitation import segmentation, similarity

    config = segmentation_config or segmentation.SegmentationConfig()
    repertoire = repertoire if repertoire is not None else segmentation.build_repertoire()
    result = segmentation.segment_recording(recording, repertoire, config)
    walks = [s for s in result.segments if s.motion == walk.name]
    if not walks:
        found = ", ".join(sorted({s.motion for s in result.segments})) or "nothing"
        raise ConfigError(f"demo: no {walk.name} segment found in {recording.path} (found: {found})")
    seg = max(walks, key=lambda s: s.end - s.start)
    phi, mask, res = segmentation.human_link_postures(recording, config)
    inside = (res.time >= seg.start) & (res.time <= seg.end) & mask
    if inside.sum() < 2:
        raise ConfigError(f"demo: the {walk.name} segment of {recording.path} is too short")
    times = res.time[inside]
    phi_seg = phi[inside]
    rate = config.rate_hz
    tau = similarity.period(
        jnp.asarray(phi_seg), frame_rate_hz=rate, min_period_s=config.min_period_s,
        max_period_s=config.max_period_s,
    ).period_s
    tau = float(tau)
    if not math.isfinite(tau):
        raise ConfigError(f"demo: no walking period found in {recording.path} [{seg.start:.2f}, {seg.end:.2f}] s")
    period_robot = float(walk.period) - float(walk.times[0])
    cycle_r = robot_cycle(walk, physics)
    ph = similarity.phase(
        jnp.asarray(phi_seg), jnp.asarray(cycle_r), tau, period_robot, rate, 120
    )
    alpha_frac = float(ph.alpha_frac)
    robot_phase = ((times - times[0]) / tau + alpha_frac) % 1.0
    cycle = fold(phi_seg, robot_phase, PHASE_BINS)
    return WalkDemonstration(
        cycle=cycle, period_s=tau, phase_frac=alpha_frac, robot_period_s=period_robot,
        source=str(recording.path), start_s=float(seg.start), end_s=float(seg.end),
    )


def procedural_recording(path: Path, seed: int = 0) -> Path:
    """The project's own demonstrator walking at normal speed (paper Sec. 5.2), as native CSV."""
    from mjx_imitation import demonstrator

    script = [
        demonstrator.Segment("stand", 2.0),
        demonstrator.Segment("walk", 12.0, period=1.1),
        demonstrator.Segment("stand", 2.0),
    ]
    demo = demonstrator.demonstrate(script, seed=seed)
    demonstrator.write(path, demo)
    return Path(path)


def target_sequence(cycle, robot_period_s: float, num_steps: int, control_dt: float):
    """The demonstrated posture at each control step of a trial: [T, 11, 3] (jnp).

    Step k is observed at robot time (k + 1) * control_dt after the start of the walk, i.e. robot
    phase ((k + 1) dt / P) mod 1; the cycle bins are in robot phase already.
    """
    bins = cycle.shape[0]
    t = (jnp.arange(num_steps) + 1.0) * control_dt
    idx = jnp.floor(((t / robot_period_s) % 1.0) * bins).astype(jnp.int32) % bins
    return jnp.asarray(cycle)[idx]


def stock_similarity(demo: WalkDemonstration, walk: viapoints.ViaPointSet, physics=None) -> float:
    """Eq. 2 between the stock robot cycle and the demonstrated cycle (both in robot phase)."""
    cyc = robot_cycle(walk, physics)
    return float(np.mean(np.sum(cyc * demo.cycle, axis=-1)))

