"""`make demo`: the main job on data the project makes itself.

1. Plays the robot's five repertoire motions (MuJoCo C) and the stock walk in MJX, and prints
   what each did.
Later stages (segmentation of the procedural demonstrator, learning, pictures) are added as they
land; see README.md.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mjx_imitation import cli  # noqa: E402  (quiet MJX import first)

cli._quiet_imports()

from mjx_imitation import playback  # noqa: E402

OUT = ROOT / "out" / "demo"


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    print("== 1. The repertoire on the simulated robot (MuJoCo C)")
    results = []
    for name in playback.repertoire_names():
        seconds = 10.0 if name == "stand" else None
        r = playback.play(name, seconds=seconds, engine="mujoco")
        results.append(r)
        steps = f", {r['steps']} steps" if r["steps"] is not None else ""
        print(f"  {name:<11} {r['sim_seconds']:5.1f} s: moved {r['distance_m']:+.3f} m, heading "
              f"{r['heading_deg']:+5.1f} deg{steps}, {'FELL at %.2f s' % r['fall_time_s'] if r['fell'] else 'did not fall'}")
    print("== 2. The stock walk in MJX (JAX; compiles once, then runs)")
    t0 = time.perf_counter()
    r = playback.play("walk", steps=10, engine="mjx")
    results.append(r)
    print(f"  walk (mjx)  {r['sim_seconds']:5.1f} s: walked {r['distance_m']:.3f} m in {r['steps']} steps, heading "
          f"{r['heading_deg']:+.1f} deg, {'FELL' if r['fell'] else 'did not fall'} ({time.perf_counter() - t0:.0f} s wall)")
    (OUT / "play.json").write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {OUT / 'play.json'}")
    return 0 if not any(x["fell"] for x in results) else 1


if __name__ == "__main__":
    sys.exit(main())
