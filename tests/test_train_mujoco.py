"""Training launches on the MuJoCo C engine: the engine recorded, the same metrics for any thread
count and memory chunking, and a kill and resume that end where the uninterrupted run ends.

configs/quick.yaml shrunk (3 weights and the baseline, 2 runs each, M = 4, 3 updates of 2-step
trials, the baseline's fit 2 x 16 trials): a launch takes a few seconds.
"""

import json

import numpy as np
import pytest

from conftest import PROJECT_ROOT
from mjx_imitation import config, rundir, train
from mjx_imitation.errors import ConfigError

QUICK = PROJECT_ROOT / "configs" / "quick.yaml"
SMALL = ["learning.num_policies=4", "learning.num_updates=3", "trial.walking_steps=2", "checkpoint_every=1",
         "sweep.baseline_fit_policies=16"]


def _compared(doc: dict) -> str:
    """What a run computed, as text (NaN, the mean over no upright trial, compares equal so)."""
    return json.dumps({k: doc[k] for k in ("per_run", "final", "viapoints", "baseline_fit", "engine")})


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("c") / "run"
    lines = []
    doc = train.train(QUICK, out, overrides=SMALL + ["engine_threads=2"], log=lines.append)
    return out, doc, lines


def test_auto_picks_the_c_engine_on_a_cpu_and_records_it(reference):
    out, doc, lines = reference
    assert lines[0] == "engine: mujoco (MuJoCo C, mujoco.rollout on 2 threads): JAX sees no GPU (engine: auto)"
    assert doc["engine"] == "mujoco" and doc["config"]["engine"] == "mujoco"
    assert config.load(out / "config.yaml").engine == "mujoco"
    assert doc["timing"]["engine_threads"] == 2
    assert doc["completed_updates"] == 3 and doc["final"] is not None
    falls = np.asarray(doc["per_run"]["cumulative_falls"])
    assert np.all(np.diff(falls, axis=1) >= 0)
    assert np.all(np.isfinite(np.asarray(doc["per_run"]["trials_distance"], float)))


@pytest.mark.parametrize("other_settings", [["engine_threads=1", "engine_memory_gb=0.002"],  # chunks of 14
                                            ["engine_memory_gb=0.004"]])  # chunks of 20
def test_same_metrics_for_any_thread_count_and_memory_chunks(reference, tmp_path, other_settings):
    _, doc, _ = reference
    other = train.train(QUICK, tmp_path / "one", overrides=SMALL + other_settings, log=lambda m: None)
    assert _compared(other) == _compared(doc)


def test_kill_and_resume_end_as_the_uninterrupted_run(reference, tmp_path):
    _, doc, _ = reference
    out = tmp_path / "b"

    def kill_in_learning(info):
        if info["phase"] == "learn" and info["update"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train.train(QUICK, out, overrides=SMALL, log=lambda m: None, progress_fn=kill_in_learning)
    assert json.loads((out / "metrics.json").read_text())["completed_updates"] == 2
    with pytest.raises(ConfigError, match=r"config differs from the stored one at: engine$"):
        train.train(QUICK, out, overrides=SMALL + ["engine=mjx"], resume=True, log=lambda m: None)
    resumed = train.train(QUICK, out, overrides=SMALL + ["engine_threads=1"], resume=True, log=lambda m: None)
    assert _compared(resumed) == _compared(doc)
    assert resumed["timing"]["resumed"] == 1 and doc["timing"]["resumed"] == 0
    assert resumed["timing"]["wall_s"] > 0 and doc["timing"]["wall_s"] > 0
    assert rundir.read_metrics(out)["completed_updates"] == 3


def test_every_learned_walk_exports_inside_the_servo_limits(reference, tmp_path):
    """Learning keeps the servo's limits by construction: every run's final walk exports without
    --allow-servo-saturation, and the export records the trial it learned on (2 steps = 1 s), a
    horizon of at least 5 s and the robustness set; play FILE plays the learned trial's length."""
    from mjx_imitation import export, playback

    out, doc, _ = reference
    for r in doc["runs"]:
        label = rundir.run_label(rundir.restore(out).setup.runs, r["index"])
        summary = export.export(out, tmp_path / f"run{r['index']}.json", run=label)
        assert summary["max_speed_deg_s"] <= summary["speed_limit_deg_s"]
        assert summary["saturated_joints"] == []
    meta = json.loads((tmp_path / "run0.json").read_text())["metadata"]
    assert meta["trial"] == {"seconds": 1.0, "walking_steps": 2}
    assert meta["robustness"]["seconds"] == 1.0 and meta["robustness"]["conditions"] == 36
    assert meta["horizon"]["seconds"] >= 5.0 and set(meta["horizon"]) == {"seconds", "fell", "fall_time_s", "distance_m"}
    assert playback.play(tmp_path / "run0.json", engine="mujoco")["sim_seconds"] == 1.0
    assert playback.play(tmp_path / "run0.json", engine="mujoco", steps=4)["sim_seconds"] == 2.0


def test_training_stores_the_robustness_of_every_final_walk(reference):
    _, doc, lines = reference
    rob = doc["robustness"]
    assert rob["conditions"] == 36 and rob["engine"] == "mujoco" and rob["seconds"] == 1.0
    for field in ("fall_fraction", "fall_fraction_se", "distance_mean_m", "distance_se_m"):
        assert len(rob["per_run"][field]) == len(doc["runs"]), field
    assert any(line.startswith("robustness set: every run's final walk over 36 conditions") for line in lines)
    assert any(line.startswith("stock walk under epsilon = 3 deg:") for line in lines)


def test_sigint_saves_a_launch_that_inherited_it_ignored(tmp_path):
    """A launch started in the background of a script (SIGINT inherited ignored) still saves and
    stops on SIGINT, as `timeout -s INT` sends it."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "bg"
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    args = [sys.executable, "-m", "mjx_imitation", "train", str(QUICK), "--out", str(out),
            *[a for s in SMALL + ["learning.num_updates=200", "sweep.baseline=false"] for a in ("--set", s)]]
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    deadline = time.time() + 240
    ckpts = out / "checkpoints"
    while time.time() < deadline and not (ckpts.is_dir() and any(p.name.isdigit() for p in ckpts.iterdir())):
        time.sleep(0.5)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    text, _ = proc.communicate(timeout=120)
    assert proc.returncode != 0, text
    assert "interrupted at checkpoint" in text, text
    assert json.loads((out / "metrics.json").read_text())["completed_updates"] >= 1
