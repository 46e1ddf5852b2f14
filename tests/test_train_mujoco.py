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


def test_same_metrics_for_any_thread_count_and_memory_chunks(reference, tmp_path):
    _, doc, _ = reference
    other = train.train(QUICK, tmp_path / "one", overrides=SMALL + ["engine_threads=1", "engine_memory_gb=0.002"],
                        log=lambda m: None)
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
    assert rundir.read_metrics(out)["completed_updates"] == 3
