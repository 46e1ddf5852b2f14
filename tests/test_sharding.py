"""The sweep on several devices (mjx_imitation.devices): bitwise the results of one device.

The runs go in chunks of a fixed size C (devices.chunk_size, a function of the run count only)
through one jitted vmap-of-C program compiled per device as a one-device program, one chunk after
another on one device, n side by side on n devices; so every run meets the same kernels whatever
the device count, and metrics.json must be the same bit for bit (with shard_map over
R / n runs per device, 4 devices against 1 differed on the quick config in 1,970 of 7,934 values
of metrics.json beyond 1e-3, the runs having diverged on last-bit differences).

The sharded cases need several devices, and JAX reads
``XLA_FLAGS=--xla_force_host_platform_device_count=4`` only when it starts, while the other test
files of this pytest process use one CPU device. So one SUBPROCESS (``_CHILD`` below) runs every
sharded case with 4 fake CPU devices and writes what it saw to a JSON file that the tests here
check. Compilation (30-160 s per MJX program on 2 cores) dominates, so the child builds ONE program
(one train.Programs; the fit and the learning phase share it: same M, same chunk shape) and
compiles it once per device, two in all (on a CPU a compiled program belongs to its device):

- devices=1: the reference (the default device);
- devices=2: 3 runs padded to 4 (2 rounds; the fit's 1 run padded to 2);
- devices=2 interrupted after the first update, resumed with devices=1 (no new program);
- devices=8 and devices=3 with 2 visible: ConfigError naming the key, before any compilation (and
  before the run directory is made), also through ``mjx-imitation train --devices 8``;
- devices.chunked_runs on a cheap batched function with C = 3 (chunks of several runs, padding).

Several hosts are stood in for by two processes on this machine (2 fake CPU devices each, joined
by jax.distributed.initialize() through JAX_COORDINATOR_ADDRESS / JAX_NUM_PROCESSES /
JAX_PROCESS_ID, CPU collectives over gloo) running the same launch with devices=2, one device of
each process (one compilation in each, both processes at once): every round's two chunks are
computed one in each process and gathered to both.

The config: configs/quick.yaml with w_S = 0 and 1 and the baseline, one run each (R = 3, an odd
count, so that 2 devices pad), 3 learning updates, 2 walking steps and the baseline's fit at the
learning M (so fit and learning share the program).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import PROJECT_ROOT
from mjx_imitation import devices
from mjx_imitation.config import TrainConfig
from mjx_imitation.errors import ConfigError

FAKE_DEVICES = 2
QUICK_YAML = PROJECT_ROOT / "configs" / "quick.yaml"
# The baseline's fit at the learning phase's M, so that both phases share one program.
QUICK = ["engine=mjx", "sweep.w_s=[0.0,1.0]", "sweep.runs_per_weight=1", "learning.num_updates=3",
         "trial.walking_steps=2", "learning.num_policies=6",
         "sweep.baseline_fit_policies=6"]  # M = 6: 3 runs x 7 trials, a small program per device count

_CHILD = r'''
import json, sys, time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_imitation import cli, devices, rundir, train
from mjx_imitation.errors import ConfigError

out_root, quick, overrides = Path(sys.argv[1]), sys.argv[2], json.loads(sys.argv[3])
report = {"visible": len(jax.devices()), "all": len(devices.select("all")), "errors": {}, "runs": {}}
programs = train.Programs()
quiet = lambda m: None

for n in (8, 3):  # more than visible: an error naming the key, before anything is built
    run = out_root / f"too_many_{n}"
    t0 = time.perf_counter()
    try:
        train.train(quick, run, overrides=overrides + [f"devices={n}"], log=quiet, programs=programs)
        report["errors"][n] = None
    except ConfigError as err:
        report["errors"][n] = {"message": str(err), "seconds": time.perf_counter() - t0,
                               "dir_made": run.exists(), "programs": len(programs)}
code = cli.main(["train", quick, "--out", str(out_root / "cli_8"), "--devices", "8"]
                + sum((["--set", s] for s in overrides), []))
report["cli_exit"] = code
report["cli_dir_made"] = (out_root / "cli_8").exists()

# chunked_runs itself, chunks of C = 3 runs (R = 7, chunks = 3): a batched function with a matrix
# product and reductions over the non-run axes, whose bits could depend on the batch it is compiled for.
w = np.random.default_rng(0).standard_normal((16, 16)).astype(np.float32)
def fn(x, k):
    y = jnp.tanh(x @ w) * jax.random.uniform(k, x.shape)
    return {"y": y, "s": jnp.sum(y * y), "n": jnp.sum(y > 0)}
x = np.random.default_rng(1).standard_normal((7, 5, 16)).astype(np.float32)
keys = np.asarray(jax.vmap(lambda r: jax.random.fold_in(jax.random.PRNGKey(0), r))(jnp.arange(7)))
calls = {}
for n in (1, 2):
    call = devices.ChunkProgram(jax.vmap(fn), chunks=3)
    calls[n] = {k: np.asarray(v) for k, v in call(devices.placement_for(n), x, keys).items()}
# the chunks alone: runs 0-2, 3-5, and run 6 with two copies of itself (the padding)
chunks = [(x[0:3], keys[0:3]), (x[3:6], keys[3:6]), (np.repeat(x[6:], 3, 0), np.repeat(keys[6:], 3, 0))]
by_chunk = [{k: np.asarray(v) for k, v in jax.jit(jax.vmap(fn))(*c).items()} for c in chunks]
report["chunked"] = {
    "shapes": {n: {k: list(v.shape) for k, v in c.items()} for n, c in calls.items()},
    "equal_to_one_device": {n: all(np.array_equal(c[k], calls[1][k]) for k in c) for n, c in calls.items()},
    "equal_to_chunk_calls": all(np.array_equal(calls[1][k], np.concatenate([b[k] for b in by_chunk])[:7])
                                for k in calls[1]),
}


def record(name, run, seconds):
    restored = rundir.restore(run)
    report["runs"][name] = {
        "seconds": seconds, "metrics_json": json.loads((run / "metrics.json").read_text()),
        "state": {k: (np.asarray(v).tolist() if not isinstance(v, dict) else
                      {f: np.asarray(a).tolist() for f, a in v.items()})
                  for k, v in restored.state.items()},
        "state_bits": {k: (np.asarray(v).tobytes().hex() if not isinstance(v, dict) else
                           {f: np.asarray(a).tobytes().hex() for f, a in v.items()})
                       for k, v in restored.state.items()},
    }


for n in (1, 2):
    run = out_root / f"devices_{n}"
    t0 = time.perf_counter()
    train.train(quick, run, overrides=overrides + [f"devices={n}"], log=quiet, programs=programs)
    record(f"devices={n}", run, time.perf_counter() - t0)
    print(f"devices={n}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
report["programs_before_resume"] = len(programs)
compilations = lambda: sum(len(u.program) for u in programs._programs.values())  # per device and shape
report["compiled_before_resume"] = compilations()


def stop_after_first(info):
    if info["update"] == 1:
        raise KeyboardInterrupt


run = out_root / "resumed"
t0 = time.perf_counter()
try:
    train.train(quick, run, overrides=overrides + ["devices=2"], log=quiet, progress_fn=stop_after_first,
                programs=programs)
except KeyboardInterrupt:
    pass
train.train(quick, run, overrides=overrides + ["devices=1"], resume=True, log=quiet, programs=programs)
record("devices=2 then resumed with devices=1", run, time.perf_counter() - t0)
report["programs"] = len(programs)
report["compiled"] = compilations()
(out_root / "report.json").write_text(json.dumps(report))
'''


_PROCESS = r'''
import sys, json
from mjx_imitation import train

m = train.train(sys.argv[2], sys.argv[1], overrides=json.loads(sys.argv[3]), log=lambda m: None)
print("DEVICES", m["timing"]["devices"])
'''


def _child_env(device_count: int) -> dict:
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={device_count}").strip()
    env["JAX_PLATFORMS"] = "cpu"
    for var in (devices.DISTRIBUTED_ENV, "JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID"):
        env.pop(var, None)
    env["PYTHONPATH"] = os.pathsep.join([str(PROJECT_ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    return env


def _quick() -> str:
    return str(QUICK_YAML)


@pytest.fixture(scope="module")
def child(tmp_path_factory):
    """Run every sharded case in one subprocess with 4 fake CPU devices; returns its report."""
    root = tmp_path_factory.mktemp("sharding")
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(root), _quick(), json.dumps(QUICK)],
        env=_child_env(FAKE_DEVICES), cwd=str(root), capture_output=True, text=True, timeout=900,
    )
    if proc.returncode != 0:
        pytest.fail(f"the 4-device subprocess failed (exit {proc.returncode}):\n{proc.stderr[-6000:]}")
    return json.loads((root / "report.json").read_text())


# What metrics.json holds of the results (the rest is config, run list, timing): all bitwise equal.
RESULT_KEYS = ("completed_updates", "per_run", "final", "viapoints", "baseline_fit")


def _assert_bitwise_same_run(got: dict, ref: dict):
    assert got["metrics_json"]["completed_updates"] == ref["metrics_json"]["num_updates"]
    assert ref["metrics_json"]["final"] is not None
    for key in RESULT_KEYS:
        assert got["metrics_json"][key] == ref["metrics_json"][key], f"metrics.json {key} differs"
    # The checkpoint's unrounded float32 arrays: the same bytes.
    assert got["state_bits"] == ref["state_bits"]


def _count_metrics_values(doc: dict) -> int:
    def leaves(x):
        if isinstance(x, dict):
            return sum(leaves(v) for v in x.values())
        if isinstance(x, list):
            return sum(leaves(v) for v in x)
        return 1
    return sum(leaves(doc[k]) for k in ("per_run", "final", "viapoints"))


def test_child_sees_fake_devices(child):
    assert child["visible"] == FAKE_DEVICES and child["all"] == FAKE_DEVICES
    assert child["runs"]["devices=1"]["metrics_json"]["timing"]["devices"] == "1 x cpu:cpu"
    assert child["runs"]["devices=2"]["metrics_json"]["timing"]["devices"] == "2 x cpu:cpu"
    assert child["programs_before_resume"] == 1  # fit and learning share it, every device set too
    assert child["compiled_before_resume"] == FAKE_DEVICES  # compiled once per device
    assert child["programs"] == 1 and child["compiled"] == FAKE_DEVICES  # the resumed launches: nothing new


def test_reference_learns_and_falls_are_counted(child):
    """The reference is a real sweep (3 runs, the fit, 3 updates, the final trial), not a degenerate one."""
    doc = child["runs"]["devices=1"]["metrics_json"]
    assert len(doc["runs"]) == 3 and doc["baseline_fit"]["completed_updates"] == 2
    theta = np.asarray(child["runs"]["devices=1"]["state"]["theta"])
    history = np.asarray(child["runs"]["devices=1"]["state"]["theta_history"])
    assert np.all(np.any(theta != history[0], axis=1))  # every run has moved
    print("values compared in metrics.json:", _count_metrics_values(doc))


def test_uneven_split_pads_and_matches_one_bitwise(child):
    # 3 runs over 2 devices: padded to 4 with a copy of the last run, the copy dropped.
    _assert_bitwise_same_run(child["runs"]["devices=2"], child["runs"]["devices=1"])


def test_resumed_on_other_devices_matches_one_bitwise(child):
    run = child["runs"]["devices=2 then resumed with devices=1"]
    assert run["metrics_json"]["timing"]["devices"] == "1 x cpu:cpu"  # the launch that finished it
    _assert_bitwise_same_run(run, child["runs"]["devices=1"])


def test_chunks_of_several_runs(child):
    """R = 7 in chunks of 3 on 1 and 2 devices: the shapes of R runs, bitwise the one-device result, and
    every chunk bitwise what the vmap-of-3 program gives for it called alone."""
    got = child["chunked"]
    for n in ("1", "2"):
        assert got["shapes"][n] == {"y": [7, 5, 16], "s": [7], "n": [7]}
        assert got["equal_to_one_device"][n], f"{n} devices"
    assert got["equal_to_chunk_calls"]


def test_too_many_devices_is_a_config_error_before_compiling(child):
    for n in ("8", "3"):
        err = child["errors"][n]
        assert err is not None, f"devices={n} with {FAKE_DEVICES} visible did not raise"
        assert err["message"].startswith(f"devices: {n} requested but only {FAKE_DEVICES} visible")
        assert not err["dir_made"] and err["programs"] == 0
        assert err["seconds"] < 30  # no MJX compilation (30-120 s here) happened
    assert child["cli_exit"] == 2 and not child["cli_dir_made"]


@pytest.mark.slow  # 90 s more on 2 cores (two processes compiling at once): `make test-slow`
def test_two_processes_match_one_bitwise(child, tmp_path):
    """jax.distributed over 2 processes of 2 devices, devices=2: one device of each process."""
    import socket

    with socket.socket() as sock:
        sock.bind(("localhost", 0))
        port = sock.getsockname()[1]
    run = tmp_path / "two_processes"
    procs = []
    for pid in range(2):
        env = _child_env(2)
        env.update(JAX_COORDINATOR_ADDRESS=f"localhost:{port}", JAX_NUM_PROCESSES="2", JAX_PROCESS_ID=str(pid))
        procs.append(subprocess.Popen(
            [sys.executable, "-c", _PROCESS, str(run), _quick(), json.dumps(QUICK + ["devices=2"])],
            env=env, cwd=str(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    outputs = []
    try:
        for proc in procs:
            outputs.append(proc.communicate(timeout=600))
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
    for pid, (proc, (out, err)) in enumerate(zip(procs, outputs)):
        assert proc.returncode == 0, f"process {pid} failed (exit {proc.returncode}):\n{err[-4000:]}"
        assert "DEVICES 2 x cpu:cpu over 2 processes" in out
    from mjx_imitation import rundir

    restored = rundir.restore(run)
    got = {"metrics_json": json.loads((run / "metrics.json").read_text()),
           "state_bits": {k: (np.asarray(v).tobytes().hex() if not isinstance(v, dict) else
                              {f: np.asarray(a).tobytes().hex() for f, a in v.items()})
                          for k, v in restored.state.items()}}
    _assert_bitwise_same_run(got, child["runs"]["devices=1"])


# In this process (one CPU device): the device selection rules, no compilation.

def test_one_device_has_no_mesh():
    assert devices.placement_for(1) is None
    assert devices.placement_for("all") is None  # one visible device
    assert devices.describe(None).startswith("1 x ")


def test_more_devices_than_visible_here():
    n = len(devices.select("all")) + 1
    with pytest.raises(ConfigError, match=rf"^devices: {n} requested but only {n - 1} visible"):
        devices.placement_for(n)


@pytest.mark.parametrize("bad", [0, -1, True, "two", 1.5])
def test_bad_device_settings(bad):
    with pytest.raises(ConfigError, match="^devices: expected a number >= 1 or 'all'"):
        devices.select(bad)


def test_chunk_size_depends_on_the_runs_only():
    assert devices.CHUNKS == 8 == TrainConfig().chunks  # the config's default is the module's
    assert [devices.chunk_size(r) for r in (1, 2, 5, 8, 9, 60)] == [1, 1, 1, 1, 2, 8]
    assert [devices.chunk_size(r, chunks=3) for r in (1, 3, 4, 7)] == [1, 1, 2, 3]


def test_padding_rule():
    p = devices.Placement(tuple(devices.select(1)) * 3)  # arithmetic only
    assert [p.padded(r) for r in (1, 2, 3, 4, 5, 60)] == [3, 3, 3, 6, 6, 60]
    # whole rounds of chunk x devices: the paper's 60 runs (C = 8) on 3 devices: 3 rounds of 24
    assert [p.padded(r, chunk=8) for r in (1, 24, 25, 60)] == [24, 24, 48, 72]


def test_chunk_program_rejects_inputs_of_different_run_counts():
    program = devices.ChunkProgram(lambda a, b: a + b)
    with pytest.raises(ValueError, match=r"disagree on the number of runs: \[2, 3\]"):
        program(None, np.zeros(2), np.zeros(3))
    assert len(program) == 0  # nothing compiled


def test_chunk_program_on_one_device_is_the_chunk_calls():
    """R = 5 in chunks of 2 (the last one padded with a copy of run 4): the outputs of R runs, each
    chunk's values those of the jitted function on that chunk, one compilation."""
    program = devices.ChunkProgram(lambda x: {"sq": x * x, "sum": x.sum(axis=1)}, chunks=3)
    x = np.arange(15, dtype=np.float32).reshape(5, 3)
    out = program(None, x)
    assert out["sq"].shape == (5, 3) and out["sum"].shape == (5,)
    np.testing.assert_array_equal(out["sq"], x * x)
    np.testing.assert_array_equal(out["sum"], x.sum(axis=1))
    assert len(program) == 1


@pytest.mark.parametrize(
    "env,asked",
    [
        ({}, False),
        ({"MJX_IMITATION_DISTRIBUTED": "1"}, True),
        ({"MJX_IMITATION_DISTRIBUTED": "0", "JAX_COORDINATOR_ADDRESS": "h:1", "JAX_NUM_PROCESSES": "2",
          "JAX_PROCESS_ID": "0"}, False),
        ({"JAX_COORDINATOR_ADDRESS": "h:1", "JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "1"}, True),
        ({"JAX_COORDINATOR_ADDRESS": "h:1"}, False),  # incomplete: not an opt-in
    ],
)
def test_distributed_is_opt_in(env, asked):
    assert devices.distributed_requested(env) is asked


def test_distributed_bad_env_is_a_config_error():
    env = {"JAX_COORDINATOR_ADDRESS": "localhost:1", "JAX_NUM_PROCESSES": "two", "JAX_PROCESS_ID": "0"}
    with pytest.raises(ConfigError, match="JAX_NUM_PROCESSES: expected an integer, got 'two'"):
        devices.initialize_distributed(env)


def test_chunks_is_a_config_key_the_program_follows():
    """`chunks` reaches the ChunkProgram and keys the compiled programs (nothing is compiled here)."""
    from mjx_imitation import config, rundir, train

    programs = train.Programs()
    got = {}
    for chunks in (8, 1, 3):
        setup = rundir.Setup.of(config.load(QUICK_YAML, [f"chunks={chunks}"]))
        target = np.zeros((setup.spec.num_control_steps, 11, 3), np.float32)  # traced only when called
        got[chunks] = programs.update(setup, target, 4).program.chunks
    assert got == {8: 8, 1: 1, 3: 3} and len(programs) == 3
    assert [devices.chunk_size(60, c) for c in (8, 1, 3)] == [8, 60, 20]
