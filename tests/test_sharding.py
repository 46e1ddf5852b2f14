"""The sweep sharded over several devices (mjx_imitation.devices): same results as one device.

The sharded cases need several devices, and JAX reads
``XLA_FLAGS=--xla_force_host_platform_device_count=4`` only when it starts, while the other test
files of this pytest process use one CPU device. So one SUBPROCESS (``_CHILD`` below) runs every
sharded case with 4 fake CPU devices and writes what it saw to a JSON file that the tests here
check. To keep compilation (40-120 s per distinct MJX program on 2 cores) small, the child compiles
exactly three programs, one per device set, and reuses them (train.compiled_update memoises):

- devices=1: the reference (the unsharded path, plain jax.jit), 4 runs;
- devices=4: 4 runs over 4 devices (even);
- devices=3: 4 runs padded to 6 over 3 devices (uneven: 2 dummy copies, dropped);
- devices=4 interrupted after the first update, resumed with devices=3 (no new program);
- devices=8 and devices=5 with 4 visible: ConfigError naming the key, before any compilation (and
  before the run directory is made), also through ``mjx-imitation train --devices 8``.

Several hosts are stood in for by two processes on this machine (2 fake CPU devices each, joined
by jax.distributed.initialize() through JAX_COORDINATOR_ADDRESS / JAX_NUM_PROCESSES /
JAX_PROCESS_ID, CPU collectives over gloo) running the same launch with devices=all: one more
compilation, in both processes at once.

The tiny config: configs/quick.yaml with 2 weights x 2 runs, no baseline, M = 2, 2 updates,
1 walking step.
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
from mjx_imitation.errors import ConfigError

FAKE_DEVICES = 4
TINY = [
    "sweep.w_s=[0.0,1.0]", "sweep.runs_per_weight=2", "sweep.baseline=false",
    "learning.num_policies=2", "learning.num_updates=2", "trial.walking_steps=1",
]

_CHILD = r'''
import json, sys, time
from pathlib import Path

import jax
import numpy as np

from mjx_imitation import cli, devices, train
from mjx_imitation.errors import ConfigError

out_root, quick, tiny = Path(sys.argv[1]), sys.argv[2], json.loads(sys.argv[3])
report = {"visible": len(jax.devices()), "all": len(devices.select("all")), "errors": {}, "runs": {}}

for n in (8, 5):  # more than visible: an error naming the key, before anything is built
    run = out_root / f"too_many_{n}"
    t0 = time.perf_counter()
    try:
        train.train(quick, run, overrides=tiny + [f"devices={n}"], write_report=False)
        report["errors"][n] = None
    except ConfigError as err:
        report["errors"][n] = {"message": str(err), "seconds": time.perf_counter() - t0,
                               "dir_made": run.exists(), "programs": len(train._UPDATES)}
code = cli.main(["train", quick, "--out", str(out_root / "cli_8"), "--devices", "8"]
                + sum((["--set", s] for s in tiny), []))
report["cli_exit"] = code
report["cli_dir_made"] = (out_root / "cli_8").exists()


def record(name, run, seconds):
    metrics = json.loads((run / "metrics.json").read_text())
    _, _, _, state = train.load_run(run)
    report["runs"][name] = {
        "seconds": seconds, "per_run": metrics["per_run"], "devices": metrics["timing"]["devices"],
        "completed_updates": metrics["completed_updates"],
        "theta": np.asarray(state["theta"]).tolist(),
        "cumulative_falls": np.asarray(state["cumulative_falls"]).tolist(),
        "metrics": {k: np.asarray(v).tolist() for k, v in state["metrics"].items()},
    }


for n in (1, 4, 3):
    run = out_root / f"devices_{n}"
    t0 = time.perf_counter()
    train.train(quick, run, overrides=tiny + [f"devices={n}"], write_report=False, log=lambda m: None)
    record(f"devices={n}", run, time.perf_counter() - t0)
    print(f"devices={n}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
report["programs_before_resume"] = len(train._UPDATES)


def stop_after_first(info):
    if info["update"] == 1:
        raise KeyboardInterrupt


run = out_root / "resumed"
t0 = time.perf_counter()
try:
    train.train(quick, run, overrides=tiny + ["devices=4"], write_report=False, log=lambda m: None,
                progress_fn=stop_after_first)
except KeyboardInterrupt:
    pass
train.train(quick, run, overrides=tiny + ["devices=3"], resume=True, write_report=False, log=lambda m: None)
record("devices=4 then resumed with devices=3", run, time.perf_counter() - t0)
report["programs"] = len(train._UPDATES)
(out_root / "report.json").write_text(json.dumps(report))
'''


_PROCESS = r'''
import sys, json
from mjx_imitation import train

m = train.train(sys.argv[2], sys.argv[1], overrides=json.loads(sys.argv[3]), write_report=False)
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


@pytest.fixture(scope="module")
def child(tmp_path_factory):
    """Run every sharded case in one subprocess with 4 fake CPU devices; returns its report."""
    root = tmp_path_factory.mktemp("sharding")
    env = _child_env(FAKE_DEVICES)
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(root), str(PROJECT_ROOT / "configs" / "quick.yaml"), json.dumps(TINY)],
        env=env, cwd=str(root), capture_output=True, text=True, timeout=900,
    )
    if proc.returncode != 0:
        pytest.fail(f"the 4-device subprocess failed (exit {proc.returncode}):\n{proc.stderr[-6000:]}")
    return json.loads((root / "report.json").read_text())


# Each run's M + 1 trials and every reduction over them stay on one device (no cross-device
# reduction), but each device's program is compiled for R / n runs instead of R, and XLA may pick
# other kernels (batched matrix products, fused reductions) for another batch size: float32 values
# may differ in the last bits, exactly as they do on ONE device between a sweep of 4 runs and one of
# 1 run (measured here: up to 8e-7 in E_L after one update). Counts (falls) must be equal.
ATOL = 1e-5
COUNTS = ("fell", "trials_falls", "cumulative_falls")


def _assert_same_run(got: dict, ref: dict):
    assert got["completed_updates"] == ref["completed_updates"] == 2
    for source in ("per_run", "metrics"):  # metrics.json (rounded to 6 decimals) and the checkpoint
        for field, values in ref[source].items():
            a, b = np.asarray(got[source][field], float), np.asarray(values, float)
            if field in COUNTS:
                np.testing.assert_array_equal(a, b, err_msg=f"{source}.{field}")
            else:
                np.testing.assert_allclose(a, b, rtol=0, atol=ATOL, err_msg=f"{source}.{field}")
    np.testing.assert_allclose(np.asarray(got["theta"]), np.asarray(ref["theta"]), rtol=0, atol=ATOL)
    np.testing.assert_array_equal(got["cumulative_falls"], ref["cumulative_falls"])


def _max_difference(got: dict, ref: dict) -> float:
    diffs = [np.max(np.abs(np.asarray(got["metrics"][f], float) - np.asarray(v, float)))
             for f, v in ref["metrics"].items()]
    return float(max(diffs + [np.max(np.abs(np.asarray(got["theta"]) - np.asarray(ref["theta"])))]))


def test_child_sees_fake_devices(child):
    assert child["visible"] == FAKE_DEVICES and child["all"] == FAKE_DEVICES
    assert child["runs"]["devices=1"]["devices"] == "1 x cpu:cpu"
    assert child["runs"]["devices=4"]["devices"] == "4 x cpu:cpu"
    assert child["runs"]["devices=3"]["devices"] == "3 x cpu:cpu"
    assert child["programs"] == child["programs_before_resume"]  # the resumed launches built nothing new


def test_four_devices_match_one(child):
    _assert_same_run(child["runs"]["devices=4"], child["runs"]["devices=1"])
    print("devices=4: largest difference from devices=1:",
          _max_difference(child["runs"]["devices=4"], child["runs"]["devices=1"]))


def test_uneven_split_pads_and_matches_one(child):
    # 4 runs over 3 devices: padded to 6 with copies of the last run, the copies dropped.
    _assert_same_run(child["runs"]["devices=3"], child["runs"]["devices=1"])
    print("devices=3: largest difference from devices=1:",
          _max_difference(child["runs"]["devices=3"], child["runs"]["devices=1"]))


def test_resume_on_other_devices_matches_one(child):
    _assert_same_run(child["runs"]["devices=4 then resumed with devices=3"], child["runs"]["devices=1"])


def test_too_many_devices_is_a_config_error_before_compiling(child):
    for n in ("8", "5"):
        err = child["errors"][n]
        assert err is not None, f"devices={n} with {FAKE_DEVICES} visible did not raise"
        assert err["message"].startswith(f"devices: {n} requested but only {FAKE_DEVICES} visible")
        assert not err["dir_made"] and err["programs"] == 0
        assert err["seconds"] < 30  # no MJX compilation (40-120 s here) happened
    assert child["cli_exit"] == 2 and not child["cli_dir_made"]


def test_two_processes_match_one(child, tmp_path):
    """jax.distributed over 2 processes x 2 devices = 4 devices, each process holding 2 runs."""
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
            [sys.executable, "-c", _PROCESS, str(run), str(PROJECT_ROOT / "configs" / "quick.yaml"),
             json.dumps(TINY + ["devices=all"])],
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
        assert "DEVICES 4 x cpu:cpu over 2 processes" in out
    from mjx_imitation import train

    metrics = json.loads((run / "metrics.json").read_text())
    _, _, _, state = train.load_run(run)
    got = {"completed_updates": metrics["completed_updates"], "per_run": metrics["per_run"],
           "theta": np.asarray(state["theta"]).tolist(),
           "cumulative_falls": np.asarray(state["cumulative_falls"]).tolist(),
           "metrics": {k: np.asarray(v).tolist() for k, v in state["metrics"].items()}}
    _assert_same_run(got, child["runs"]["devices=1"])
    print("2 processes x 2 devices: largest difference from devices=1:",
          _max_difference(got, child["runs"]["devices=1"]))


# In this process (one CPU device): the device selection rules, no compilation.

def test_one_device_keeps_the_unsharded_path():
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


def test_padding_rule():
    p = devices.Placement(tuple(devices.select(1)) * 3, mesh=None)  # arithmetic only, no mesh
    assert [p.padded(r) for r in (1, 2, 3, 4, 5, 60)] == [3, 3, 3, 6, 6, 60]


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
