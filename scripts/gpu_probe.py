"""One device: seconds per learning update for several chunk counts, and whether the results are
deterministic.

    python scripts/gpu_probe.py CONFIG CHUNKS[,CHUNKS...] [--updates N] [--out FILE] [--set k=v ...]

For each chunk count (the config's ``chunks``; 1 = all R runs in one call, one batch)
it compiles the update, runs N updates from the stock via-points and prints one JSON line:
compile-and-first-update seconds, the later updates' seconds, physics steps per second, and two
determinism checks:

- ``update0_distance_spread_m``: every non-baseline run plays the same stock via-points at update
  0, so their distances should be equal; the spread (max - min) is what batch position changes.
- ``repeat_bitwise``: update 0 run again from the same state with the same keys gives bit-identical
  metrics and via-points.

``xla_cpu.configure`` turns XLA's deterministic GPU kernels on (the project's default); run it once
so and once under ``XLA_FLAGS=--xla_gpu_deterministic_ops=false`` to see what that default costs
and buys. Lines are also appended to ``--out`` as they come, so a run cut short keeps
what it measured.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config")
    p.add_argument("chunks", help="comma-separated chunk counts, e.g. 8,1")
    p.add_argument("--updates", type=int, default=3)
    p.add_argument("--out", type=Path)
    p.add_argument("--set", action="append", default=[], dest="overrides")
    args = p.parse_args(argv)

    from mjx_imitation import xla_cpu
    xla_cpu.configure()
    import os

    import jax
    import numpy as np

    from mjx_imitation import config, devices, rundir, train
    from mjx_imitation import demonstration as demo_lib
    from mjx_imitation.learning import sweep

    cfg = config.load(args.config, args.overrides)
    setup = rundir.Setup.of(cfg)
    with tempfile.TemporaryDirectory() as tmp:
        demo = train.prepare_demonstration(cfg, Path(tmp), setup.walk, lambda m: None)
    spec = setup.spec
    target = demo_lib.target_sequence(demo.cycle, demo.robot_period_s, spec.num_control_steps,
                                      spec.control_dt)
    runs, M = setup.runs, cfg.learning.num_policies
    R = runs.count
    params = runs.learning_params(cfg)
    learners = [r for r in range(R) if not runs.baseline[r]]  # all play the stock walk at update 0

    def emit(doc: dict) -> None:
        line = json.dumps(doc)
        print(line, flush=True)
        if args.out:
            with open(args.out, "a") as f:
                f.write(line + "\n")

    emit({"device": jax.devices()[0].device_kind, "xla_flags": os.environ.get("XLA_FLAGS", ""),
          "runs": R, "M": M, "physics_steps": spec.physics_steps,
          "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())})
    theta0 = np.tile(setup.layout.theta0().astype(np.float32), (R, 1))
    for chunks in [int(c) for c in args.chunks.split(",")]:
        # the same setup with another chunk count (a config key: it is part of what a run computes)
        chunked = dataclasses.replace(setup, cfg=dataclasses.replace(cfg, chunks=chunks))
        update = train.Programs().update(chunked, target, M)
        start = sweep.RunState(theta0, np.zeros(R, np.int32))
        state, times, first = start, [], None
        for u in range(args.updates):
            keys = sweep.run_keys(cfg.seed, runs, sweep.LEARN_PHASE, u)
            t0 = time.perf_counter()
            state, m = update(state, params, keys)
            jax.block_until_ready(m)
            times.append(time.perf_counter() - t0)
            if u == 0:
                first = (jax.tree.map(np.asarray, state), jax.tree.map(np.asarray, m))
        again = update(start, params, sweep.run_keys(cfg.seed, runs, sweep.LEARN_PHASE, 0))
        again = jax.tree.map(np.asarray, again)
        same = all(np.array_equal(a, b, equal_nan=True) for a, b in
                   zip(jax.tree.leaves(first), jax.tree.leaves(again)))
        d0 = np.asarray(first[1].distance)[learners]
        later = times[1:] or times
        emit({"chunks": chunks, "chunk_runs": devices.chunk_size(R, chunks), "first_update_s": round(times[0], 2),
              "update_s": [round(t, 3) for t in times[1:]], "median_update_s": round(float(np.median(later)), 3),
              "physics_steps_per_s": round(R * (M + 1) * spec.physics_steps / float(np.median(later))),
              "update0_distance_spread_m": float(d0.max() - d0.min()),
              "update0_distance_mean_m": float(d0.mean()), "repeat_bitwise": bool(same)})


if __name__ == "__main__":
    main()
