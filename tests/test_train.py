"""Training launches: config errors before compiling, a tiny sweep, determinism and resume.

One tiny program (2 runs, M = 3, 1 walking step, no baseline) is compiled once and shared by every
launch in this file (one train.Programs for the module). The exported final via-points are played
again by ``play`` and must give what the run's ``final`` trial states (measured = exported).
"""

import json
import re

import numpy as np
import pytest

from conftest import PROJECT_ROOT
from mjx_imitation import config, export, playback, progress, rundir, train
from mjx_imitation.cli import train as cli_train
from mjx_imitation.errors import ConfigError
from mjx_imitation.learning import sweep

TINY = [
    "sweep.w_s=[0.0, 1.0]", "sweep.runs_per_weight=1", "sweep.baseline=false",
    "learning.num_policies=3", "learning.num_updates=3", "trial.walking_steps=1", "checkpoint_every=1",
    "engine=mjx",  # the MJX engine on CPU, as CI tests it (tests/test_train_mujoco.py: the C engine)
]
QUICK = PROJECT_ROOT / "configs" / "quick.yaml"
PROGRAMS = train.Programs()


@pytest.mark.parametrize(
    "override,message",
    [
        ("learning.num_polices=3", "learning.num_polices: unknown key (known: num_policies"),
        ("learning.num_policies=1", "learning.num_policies: M must be >= 2, got 1"),
        ("chunks=0", "chunks: must be >= 1, got 0"),
        ("learning.num_policies=many", "learning.num_policies: expected an integer, got 'many'"),
        ("sweep.w_s=[0.0, 1.5]", "sweep.w_s[1]: w_S must be a number in [0, 1], got 1.5"),
        ("learning.epsilon_deg=0", "learning.epsilon_deg: epsilon must be > 0, got 0.0"),
        ("learning.step_rule=fast", "learning.step_rule: expected one of 'paper', 'kohl_stone'"),
        ("learning.joints=[left_toe]", "learning.joints[0]: unknown joint 'left_toe'"),
        ("physics.timestep=0.5", "physics.timestep must be in"),
        ("devices=0", "devices: expected a number >= 1 or 'all'"),
        ("trial=3", "trial: expected a mapping"),
    ],
)
def test_bad_config_is_an_error_before_compiling(tmp_path, override, message):
    with pytest.raises(ConfigError) as err:
        train.train(QUICK, tmp_path / "run", overrides=[override])
    assert message in str(err.value)
    assert not (tmp_path / "run").exists()  # nothing written, nothing compiled


def test_missing_demonstration(tmp_path):
    with pytest.raises(ConfigError, match=r"demo.path: no such recording: .*nowhere.csv"):
        train.train(QUICK, tmp_path / "run", overrides=[f"demo.path={tmp_path}/nowhere.csv"])


def test_config_files_load_and_paper_is_the_paper():
    paper = config.load(PROJECT_ROOT / "configs" / "paper.yaml")
    assert paper.learning.num_policies == 100 and paper.learning.num_updates == 100
    assert paper.trial.walking_steps == 10 and paper.sweep.runs_per_weight == 5
    assert paper.sweep.w_s == tuple(round(0.1 * i, 1) for i in range(11))
    assert paper.sweep.baseline_fit_updates * paper.sweep.baseline_fit_policies == 10_000
    assert sweep.Runs.of(paper).count == 60
    config.load(QUICK)


def test_overrides_parse_yaml_values():
    cfg = config.load(QUICK, ["learning.eta_deg=0.5", "sweep.w_s=[0.2]", "demo.format=native"])
    assert cfg.learning.eta_deg == 0.5 and cfg.sweep.w_s == (0.2,) and cfg.demo.format == "native"
    cfg2 = config.load(QUICK, {"learning.eta_deg": 0.25})
    assert cfg2.learning.eta_deg == 0.25


LOGS: dict[str, list[str]] = {}  # what each module-scoped launch logged


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("train") / "a"
    LOGS["uninterrupted"] = lines = []
    metrics = train.train(QUICK, out, overrides=TINY, programs=PROGRAMS, log=lines.append)
    return out, metrics


def test_log_says_what_compiles_and_when_it_ends(uninterrupted):
    lines = LOGS["uninterrupted"]
    compiling = [i for i, line in enumerate(lines) if line.startswith("compiling ")]
    assert len(compiling) == 1, lines  # no baseline: the learning update only
    assert lines[compiling[0]].startswith(
        "compiling the learning update (2 runs x 4 trials of 1 step; 0.5-3 min on CPU, once per launch) ...")
    learn = [i for i, line in enumerate(lines) if line.startswith("[learn")]
    assert [lines[i][:12] for i in learn] == ["[learn   1/3", "[learn   2/3", "[learn   3/3"]
    assert compiling[0] < learn[0]
    assert re.fullmatch(r"compiled the learning update: compile \+ update 1 took \d+\.\d\d s",
                        lines[learn[0] - 1])
    # The ETA comes from the updates after the first (no compilation in them): none on update 1,
    # the rest (one update and the final trial) after update 2, nothing left after update 3.
    assert "ETA" not in lines[learn[0]] and "ETA" not in lines[learn[2]]
    assert re.match(r"\[learn   2/3\] +\d+\.\d\d s  ETA \d+(\.\d)? s  via-points of update 1:  w_S=0\.0: D ",
                    lines[learn[1]]), lines[learn[1]]
    assert lines[-1].startswith("[final] via-points of update 3:")
    assert not any("\r" in line for line in lines)  # lines for a log, never an in-place bar


def test_progress_line_and_eta_format():
    assert [progress.format_duration(s) for s in (0, 4.24, 9.96, 42.4, 59.6, 195, 3600 + 5 * 60 + 7)] == [
        "0.0 s", "4.2 s", "10 s", "42 s", "1m 00s", "3m 15s", "1h 05m"]
    # the first item (the compile) is left out of the rate once a second is done
    assert progress.remaining_s([60.0, 2.0, 4.0], 10) == 30.0
    assert progress.remaining_s([60.0], 2) == 120.0
    assert progress.remaining_s([], 3) is None
    assert progress.remaining_s([60.0, 2.0], 0) == 0.0
    groups = {"w_S=0.6": {"distance_m": 0.1234, "similarity": 0.5, "cumulative_falls": 2.0}}
    info = {"phase": "learn", "update": 3, "of": 12, "evaluated_update": 2, "seconds": 21.7,
            "groups": groups, "phase_eta_s": 195.0, "launch_eta_s": 195.0}
    assert progress.update_line(info) == (
        "[learn   3/12]  21.70 s  ETA 3m 15s  via-points of update 2:  w_S=0.6: D 0.123 S 0.500 falls 2")
    fit = dict(info, phase="fit", update=1, of=4, phase_eta_s=None, launch_eta_s=None)
    assert progress.update_line(fit).startswith("[fit   1/4]  21.70 s  via-points of update 2:")
    fit.update(update=2, phase_eta_s=43.4, launch_eta_s=400.0)
    assert "  ETA fit 43 s, launch ~6m 40s  via-points" in progress.update_line(fit)
    fit.update(update=4, phase_eta_s=0.0)
    assert "  ETA launch ~6m 40s  via-points" in progress.update_line(fit)
    done = dict(info, update=12, phase_eta_s=0.0, launch_eta_s=0.0)
    assert "ETA" not in progress.update_line(done)


def test_fit_eta_counts_the_learning_phase_still_to_come():
    class Update:  # an update of sweep.make_update's shape: .program counts its compilations
        program = []

    setup = rundir.Setup.of(config.load(QUICK))  # 8 runs x 16 trials; fit: 2 runs x 17, 2 updates
    loop = train._Loop(setup, None, None, Update(), Update(), None)
    assert loop.compile_notice(0).startswith("compiling the baseline's fit update (2 runs x 17 trials of 4 steps")
    assert loop._etas("fit", 1) == (None, None)
    loop.timing["first_update_s"]["fit"] = 40.0  # compile + update
    loop.later_s["fit"] = [2.0]
    assert loop.compile_notice(1) is None  # the phase's first update is done
    phase, launch = loop._etas("fit", 1)
    per_learning_update = 2.0 * (8 * 16) / (2 * 17)
    assert phase == 2.0 and launch == pytest.approx(2.0 + 38.0 + 7 * per_learning_update)  # 6 + final
    loop.later_s["learn"] = [3.0, 5.0]
    assert loop._etas("learn", 4) == (12.0, 12.0)  # updates 5, 6 and the final trial
    assert loop._etas("learn", 6) == (0.0, 0.0)


def test_quiet_log_keeps_only_warnings(capsys):
    for msg in ("training: 2 runs", "[learn   1/3]   1.00 s  via-points of update 0:", "compiling the x ...",
                "warning: checkpoints/4: corrupt", "interrupted at checkpoint 2 of 3; saved"):
        cli_train.quiet_log(msg)
    out, err = capsys.readouterr()
    assert out == "" and err == "warning: checkpoints/4: corrupt\ninterrupted at checkpoint 2 of 3; saved\n"


def test_tiny_sweep_writes_its_run_directory(uninterrupted):
    out, metrics = uninterrupted
    for name in ("config.yaml", "metrics.json", "demonstration.npz", "demonstration.csv"):
        assert (out / name).exists(), name
    assert sorted(p.name for p in (out / "checkpoints").iterdir() if p.name.isdigit())[-1] == "3"
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk["completed_updates"] == 3 and on_disk["groups"] == ["w_S=0.0", "w_S=1.0"]
    for field in ("distance", "cumulative_falls", "e_m", "similarity", "e_l", "trials_distance"):
        values = np.asarray(on_disk["per_run"][field], dtype=float)
        assert values.shape == (2, 3) and np.all(np.isfinite(values)), field
    falls = np.asarray(on_disk["per_run"]["cumulative_falls"])
    assert np.all(np.diff(falls, axis=1) >= 0)  # cumulative
    assert 0.5 < on_disk["demonstration"]["period_s"] < 1.6
    assert (config.load(out / "config.yaml").to_dict() == config.load(QUICK, TINY).to_dict())


def test_same_seed_same_result_and_resume_after_a_kill(uninterrupted, tmp_path):
    _, reference = uninterrupted
    out = tmp_path / "b"

    def kill_after_two(info):
        if info["update"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train.train(QUICK, out, overrides=TINY, programs=PROGRAMS, log=lambda m: None, progress_fn=kill_after_two)
    partial = json.loads((out / "metrics.json").read_text())
    assert partial["completed_updates"] == 2
    with pytest.raises(ConfigError, match="already holds a run"):
        train.train(QUICK, out, overrides=TINY, programs=PROGRAMS, log=lambda m: None)
    with pytest.raises(ConfigError, match=r"config differs from the stored one at: learning.eta_deg"):
        train.train(QUICK, out, overrides=TINY + ["learning.eta_deg=9"], resume=True, programs=PROGRAMS, log=lambda m: None)
    lines = []
    resumed = train.train(QUICK, out, overrides=TINY, resume=True, programs=PROGRAMS, log=lines.append)
    assert not any(line.startswith(("compiling", "compiled")) for line in lines), lines  # shared Programs
    for field in reference["per_run"]:
        np.testing.assert_array_equal(np.asarray(resumed["per_run"][field]),
                                      np.asarray(reference["per_run"][field]), err_msg=field)
    assert resumed["final"] == reference["final"]
    assert resumed["viapoints"] == reference["viapoints"]


def test_load_run_restores_the_latest_checkpoint(uninterrupted):
    out, _ = uninterrupted
    run = rundir.restore(out)
    layout, runs, state = run.setup.layout, run.setup.runs, run.state
    assert int(state["step"]) == 3 and state["theta"].shape == (runs.count, layout.size)
    assert np.all(state["theta"] >= layout.lower - 1e-6) and np.all(state["theta"] <= layout.upper + 1e-6)


def test_final_trial_and_learning_diagnostics(uninterrupted):
    out, metrics = uninterrupted
    doc = rundir.read_metrics(out)
    final = doc["final"]
    assert final["update"] == 3 and final["checkpoint_step"] == 3
    for field in rundir.trial_fields():
        assert len(final["per_run"][field]) == 2, field
    per_run = doc["per_run"]
    P = len(doc["parameters"])
    moved = np.asarray(per_run["moved_up"]) + np.asarray(per_run["moved_down"]) + np.asarray(per_run["stayed"])
    np.testing.assert_array_equal(moved, np.full((2, 3), P))
    assert np.all((np.asarray(per_run["trials_fall_fraction"]) >= 0) & (np.asarray(per_run["trials_fall_fraction"]) <= 1))
    # via-points kept at update 0, every checkpoint and the end; update 0 is the stock walk
    assert doc["viapoints"]["updates"] == [0, 1, 2, 3]
    theta = np.asarray(doc["viapoints"]["theta_deg"])
    assert theta.shape == (4, 2, P)
    run = rundir.restore(out)
    np.testing.assert_allclose(theta[0], np.degrees(np.tile(run.setup.layout.theta0(), (2, 1))), atol=1e-3)
    np.testing.assert_allclose(theta[-1], np.degrees(run.state["theta"]), atol=1e-3)


@pytest.mark.parametrize("engine,tolerance_m", [("mjx", 1e-3), ("mujoco", 5e-3)])
def test_exported_walk_plays_as_measured(uninterrupted, tmp_path, engine, tolerance_m):
    """What is exported is what was measured: play the exported file and get the final trial's
    distance and fall (MJX to the millimetre; MuJoCo C, a different integrator implementation,
    within 5 mm over the trial)."""
    out, _ = uninterrupted
    doc = rundir.read_metrics(out)
    programs = playback.Programs()  # the two files play one compiled rollout
    for index, selector in enumerate(["w_S=0.0,seed=0", "w_S=1.0,seed=0"]):
        path = tmp_path / f"run{index}.json"
        summary = export.export(out, path, run=selector)
        assert summary["update"] == doc["final"]["update"] and summary["metrics_source"] == "metrics.json final"
        assert summary["distance_m"] == pytest.approx(doc["final"]["per_run"]["distance"][index], abs=1e-6)
        played = playback.play(path, steps=1, engine=engine, programs=programs)
        assert played["distance_m"] == pytest.approx(doc["final"]["per_run"]["distance"][index], abs=tolerance_m)
        assert played["fell"] == bool(doc["final"]["per_run"]["fell"][index])
