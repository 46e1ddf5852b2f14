"""Design the stock walk: a two-step cycle of 15 via-points, written to assets/motions/walk.yaml.

How the stock walk was made (run this script to remake it; the YAML is what the robot plays):
an open-loop, quasi-static gait of the kind hobby humanoids use. Over one cycle of period T
(two steps):
  * the pelvis sways sideways over the stance foot: hip roll = +-sway*sin(2 pi phi), with the
    ankle roll opposite so the soles stay flat;
  * each foot's position relative to its hip follows a stance phase (moving back by `step` at
    constant speed) and a swing phase (forward by `step` with a half-sine lift), the right foot
    swinging while the weight is on the left (phi in [ds, 0.5 - ds]) and the left foot half a
    cycle later;
  * hip, knee and ankle pitch come from planar two-link inverse kinematics of that foot position
    (thigh 0.065 m, shank 0.065 m), with the ankle keeping the sole parallel to the floor;
  * the arms swing opposite to the legs.
The gait is then sampled at 15 evenly spaced via-points per cycle; between them the robot plays the
cubic curves of Eqs. 5-7 with the `neighbours` velocity rule, exactly like every other motion.

Usage: python scripts/design_walk.py [--check]   (--check also plays it in MuJoCo C at +-20% friction
and servo gains and prints distance, heading drift and falls).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
THIGH_M = 0.065
SHANK_M = 0.065

# The stock gait: chosen to be stable and modest (slower than it could be, like the paper's
# "stable but slower" original walk) so that learning has room to improve it.
STOCK = dict(
    period_s=1.0,  # two steps
    sway_deg=10.0,
    hip_height_m=0.122,  # hip pitch axis above the ankle axis in stance
    step_m=0.02,
    lift_m=0.015,
    double_support=0.05,  # fraction of the cycle with both feet down, at each step change
    arm_swing_deg=10.0,
    arm_out_deg=8.0,
)
NUM_VIAPOINTS = 15


def leg_ik(x: float, h: float) -> tuple[float, float, float]:
    """Hip pitch, knee pitch, ankle pitch (rad) putting the ankle at (x forward, h below the hip)."""
    d = min(math.hypot(x, h), THIGH_M + SHANK_M - 1e-6)
    knee = math.pi - math.acos((THIGH_M**2 + SHANK_M**2 - d * d) / (2 * THIGH_M * SHANK_M))
    hip = math.atan2(x, h) + math.acos((THIGH_M**2 + d * d - SHANK_M**2) / (2 * THIGH_M * d))
    return hip, knee, knee - hip


def _foot(phase: float, p: dict) -> tuple[float, float]:
    """(forward offset, lift) of one foot at its own phase; swing in [ds, 0.5 - ds]."""
    ds, step, lift = p["double_support"], p["step_m"], p["lift_m"]
    if ds <= phase < 0.5 - ds:
        u = (phase - ds) / (0.5 - 2 * ds)
        return -step / 2 + step * (0.5 - 0.5 * math.cos(math.pi * u)), lift * math.sin(math.pi * u)
    u = ((phase - (0.5 - ds)) % 1.0) / (0.5 + 2 * ds)
    return step / 2 - step * u, 0.0


def gait_pose(phi: float, p: dict) -> dict[str, float]:
    """Joint angles (degrees, by name) at cycle phase phi in [0, 1)."""
    sway = math.radians(p["sway_deg"]) * math.sin(2 * math.pi * phi)
    pose: dict[str, float] = {}
    feet = {"right": _foot(phi, p), "left": _foot((phi + 0.5) % 1.0, p)}
    for side, (x, z) in feet.items():
        hip, knee, ankle = leg_ik(x, p["hip_height_m"] - z)
        # Weight to the left (sway > 0): left hip adducts, right hip abducts (abduction positive).
        roll = -sway if side == "left" else sway
        pose[f"{side}_hip_roll"] = math.degrees(roll)
        pose[f"{side}_hip_pitch"] = math.degrees(hip)
        pose[f"{side}_knee_pitch"] = math.degrees(knee)
        pose[f"{side}_ankle_pitch"] = math.degrees(ankle)
        pose[f"{side}_ankle_roll"] = -math.degrees(roll)
    arm = p["arm_swing_deg"] * math.sin(2 * math.pi * phi)
    pose["left_shoulder_pitch"] = arm
    pose["right_shoulder_pitch"] = -arm
    pose["left_shoulder_roll"] = p["arm_out_deg"]
    pose["right_shoulder_roll"] = p["arm_out_deg"]
    return pose


def walk_yaml(p: dict = STOCK) -> str:
    period = p["period_s"]
    poses = [gait_pose(k / NUM_VIAPOINTS, p) for k in range(NUM_VIAPOINTS)]
    joints = list(poses[0])
    lines = [
        "# The stock walk: a loopable cycle of two steps, 15 via-points. Made by scripts/design_walk.py",
        "# (an open-loop quasi-static gait: sideways sway over the stance foot, foot paths by leg IK);",
        "# edit this file or that script's STOCK parameters. Angles in degrees, times in seconds.",
        "name: walk",
        "loop: true",
        f"period: {period}",
        "velocity_rule: neighbours",
        "steps_per_cycle: 2",
        f"joints: [{', '.join(joints)}]",
        "viapoints:",
    ]
    for k, pose in enumerate(poses):
        t = round(k * period / NUM_VIAPOINTS, 6)
        angles = ", ".join(f"{pose[j]:.3f}" for j in joints)
        lines.append(f"  - {{time: {t}, angles: [{angles}]}}")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(ROOT / "assets" / "motions" / "walk.yaml"))
    ap.add_argument("--check", action="store_true", help="play it in MuJoCo C at +-20%% friction/gains")
    args = ap.parse_args()
    Path(args.out).write_text(walk_yaml())
    print(f"wrote {args.out}")
    if args.check:
        from mjx_imitation import playback, robot

        for fs in (0.8, 1.0, 1.2):
            for gs in (0.8, 1.0, 1.2):
                phys = robot.PhysicsConfig(friction_scale=fs, gain_scale=gs)
                r = playback.play("walk", steps=10, engine="mujoco", physics=phys)
                print(f"friction x{fs} gains x{gs}: distance {r['distance_m']:.3f} m, "
                      f"heading {r['heading_deg']:+.1f} deg, fell {r['fell']}")


if __name__ == "__main__":
    main()
