"""Bounded, lossless, quiet: every command refuses an output that is one of its inputs before it
reads or writes anything; every numeric option, config size and motion length is checked against a
stated limit; parser failures (deep nesting, huge integers) and argparse's refusals are one line,
``error: ...``, exit code 2. Everything here is refused before any simulation, so it is fast."""

from __future__ import annotations

import os

import pytest

from conftest import PROJECT_ROOT
from mjx_imitation import cli, config, resources, rollout, robot, rundir, viapoint_files
from mjx_imitation.cli import _common
from mjx_imitation.cli import bench as bench_cli
from mjx_imitation.cli import play as play_cli
from mjx_imitation.cli import render as render_cli
from mjx_imitation.cli import view as view_cli
from mjx_imitation.errors import ConfigError, InputFileError, OutputError

QUICK = PROJECT_ROOT / "configs" / "quick.yaml"
WALK = PROJECT_ROOT / "mjx_imitation" / "assets" / "motions" / "walk.yaml"


def one_error_line(capsys) -> str:
    captured = capsys.readouterr()
    err = captured.err.splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), captured.err
    assert "Traceback" not in captured.err and "usage:" not in captured.err
    return err[0]


def snapshot(path):
    return path.read_bytes(), path.stat().st_mtime_ns


def motion_text(last: float = 1.0, period: float | None = None, unit: str = "s") -> str:
    loop = f"loop: true\nperiod: {period}\n" if period is not None else ""
    return (f"joints: [head_yaw]\ntime_unit: {unit}\n{loop}viapoints:\n"
            f"  - {{time: 0, angles: [0]}}\n  - {{time: {last}, angles: [5]}}\n")


# ------------------------------------------------------------------------------------------------
# outputs never clobber inputs


def _run_dir(tmp_path):
    run = tmp_path / "run"
    (run / "checkpoints" / "4").mkdir(parents=True)
    (run / "config.yaml").write_text("seed: 0\n")
    (run / "metrics.json").write_text("{}\n")
    return run


def _cases(tmp_path):
    """(argv, the input that must stay whole, the output as named in the error, how) per command."""
    t = tmp_path
    motion = t / "m.yaml"
    motion.write_text(motion_text())
    cfg = t / "c.yaml"
    cfg.write_text("physics:\n  timestep: 0.005\n")
    rec = t / "rec.csv"
    rec.write_text("recording\n")
    png_rec = t / "person.png"
    png_rec.write_text("recording\n")
    json_rec = t / "out" / "walker.json"
    json_rec.parent.mkdir()
    json_rec.write_text("{}\n")
    rrd = t / "old.rrd"
    rrd.write_text("recording\n")
    mp4 = t / "clip.mp4"
    mp4.write_text("recording\n")
    servo = t / "servo.yaml"
    servo.write_text("joints: {}\n")
    train_cfg = t / "train.rrd"
    train_cfg.write_text(QUICK.read_text())
    run = _run_dir(t)
    link = t / "link.json"
    link.symlink_to(motion)
    hard = t / "hard.json"
    os.link(cfg, hard)
    return {
        "play --json": (["play", str(motion), "--json", str(motion)], motion, "is"),
        "play --json symlink": (["play", str(motion), "--json", str(link)], motion, "resolves to"),
        "play --json config": (["play", "walk", "--config", str(cfg), "--json", str(cfg)], cfg, "is"),
        "bench --json hard link": (["bench", "--config", str(cfg), "--json", str(hard)], cfg, "resolves to"),
        "segment --json": (["segment", str(rec), "--json", str(rec)], rec, "is"),
        "segment --plot": (["segment", str(png_rec), "--plot", str(png_rec)], png_rec, "is"),
        "segment --out-dir": (["segment", str(json_rec), "--out-dir", str(json_rec.parent)], json_rec, "is"),
        "export --out metrics": (["export", str(run), "--out", str(run / "metrics.json")],
                                 run / "metrics.json", "is"),
        "export --out from a checkpoint": (["export", str(run / "checkpoints" / "4"), "--out",
                                            str(run / "config.yaml")], run / "config.yaml", "is"),
        "export --out servo map": (["export", str(run), "--servo-map", str(servo), "--out", str(servo)],
                                   servo, "is"),
        "view --save": (["view", str(rrd), "--save", str(rrd)], rrd, "is"),
        "render --out": (["render", str(mp4), "--out", str(mp4), "--no-png"], mp4, "is"),
        "render PNG strip": (["render", str(png_rec), "--out", str(t / "person.mp4")], png_rec, "is"),
        "train --rerun save": (["train", str(train_cfg), "--out", str(t / "new-run"), "--rerun",
                                f"save:{train_cfg}"], train_cfg, "is"),
    }


CASES = ["play --json", "play --json symlink", "play --json config", "bench --json hard link",
         "segment --json", "segment --plot", "segment --out-dir", "export --out metrics",
         "export --out from a checkpoint", "export --out servo map", "view --save", "render --out",
         "render PNG strip", "train --rerun save"]
NO_OUTPUT_OPTION = {"evaluate"}  # writes only DIR/evaluation.json, a name of its own


def test_every_command_with_an_output_is_covered(tmp_path):
    cases = _cases(tmp_path)
    assert sorted(cases) == sorted(CASES)
    covered = {argv[0] for argv, _, _ in cases.values()} | {"report"}  # report: its own test below
    assert {c.NAME for c in cli.COMMANDS} - covered <= NO_OUTPUT_OPTION


@pytest.mark.parametrize("case", CASES)
def test_an_output_that_is_an_input_is_refused_untouched(tmp_path, capsys, case):
    argv, kept, how = _cases(tmp_path)[case]
    before = snapshot(kept)
    listing = sorted(p.name for p in tmp_path.iterdir())
    assert cli.main(argv) == 2
    line = one_error_line(capsys)
    assert f": {how} the input {kept}; an output never overwrites an input (write it elsewhere)" in line, line
    assert snapshot(kept) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == listing  # nothing made (no run directory)


def test_an_output_in_a_runs_checkpoints_is_refused(tmp_path, capsys):
    run = _run_dir(tmp_path)
    for argv, option in ((["export", str(run), "--out"], "--out"), (["view", str(run), "--save"], "--save"),
                         (["render", str(run), "--out"], "--out")):
        out = run / "checkpoints" / "4" / ("x.rrd" if option == "--save" else "x.mp4")
        assert cli.main(argv + [str(out)]) == 2
        assert one_error_line(capsys) == (f"error: {option} {out}: lies in {run / 'checkpoints'}, which this "
                                          "command reads (write it elsewhere)")
    assert sorted(p.name for p in (run / "checkpoints" / "4").iterdir()) == []


def test_report_never_writes_over_the_runs_files(tmp_path, capsys):
    run = _run_dir(tmp_path)
    (run / "report.md").symlink_to(run / "metrics.json")
    before = snapshot(run / "metrics.json")
    assert cli.main(["report", str(run)]) == 2
    assert one_error_line(capsys) == (f"error: report {run / 'report.md'}: resolves to the input "
                                      f"{run / 'metrics.json'}; an output never overwrites an input "
                                      "(write it elsewhere)")
    assert snapshot(run / "metrics.json") == before


def test_distinct_outputs_pass_the_check(tmp_path):
    motion = tmp_path / "m.yaml"
    motion.write_text(motion_text())
    _common.check_outputs_not_inputs([("--json", tmp_path / "new.json"), ("--json", "-"), ("--plot", None)],
                                     [motion, None, tmp_path / "missing.csv"])
    run = _run_dir(tmp_path)
    _common.check_outputs_not_inputs([("--out", run / "walk.json")], [run])  # beside the run's files
    with pytest.raises(OutputError):
        _common.check_outputs_not_inputs([("--out", run / "metrics.json")], [run])


def test_single_file_outputs_are_replaced_whole(tmp_path, monkeypatch):
    """A write that fails (here the rename) leaves the old file whole and no temporary."""
    out = tmp_path / "out.png"
    out.write_bytes(b"old")

    def fail(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError):
        rundir.write_bytes_atomic(out, b"new" * 1000)
    with pytest.raises(OutputError, match=r"out.png: cannot write: No space left on device"):
        _common.write_text_atomic(out, "new")
    assert out.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["out.png"]
    monkeypatch.undo()
    rundir.write_bytes_atomic(out, b"new")
    assert out.read_bytes() == b"new" and sorted(p.name for p in tmp_path.iterdir()) == ["out.png"]


def test_the_segmentation_plot_is_written_whole(tmp_path, monkeypatch):
    from mjx_imitation import plots

    written = {}
    monkeypatch.setattr(plots, "segmentation_figure", lambda results, titles: plots.plt.figure())
    monkeypatch.setattr(rundir, "write_bytes_atomic", lambda path, data: written.update({path: data}))
    path = plots.plot_segmentation([], tmp_path / "seg.svg")
    assert list(written) == [path] and written[path].lstrip().startswith(b"<?xml")
    assert not path.exists()  # only through the atomic writer


# ------------------------------------------------------------------------------------------------
# numeric options: finite, positive where they must be, within a stated limit

H = resources.SIM_MAX_SECONDS
NUMERIC = [
    (["play", "walk", "--seconds", "inf"], f"--seconds must be a finite number in (0, {H:g}] s, got inf"),
    (["play", "walk", "--seconds", "nan"], f"--seconds must be a finite number in (0, {H:g}] s, got nan"),
    (["play", "walk", "--seconds", "0"], "--seconds must be > 0, got 0.0"),
    (["play", "walk", "--seconds", "1e12"], f"--seconds must be at most {H:g} s (6 h), got 1000000000000.0"),
    (["play", "walk", "--steps", "0"], "--steps must be >= 1, got 0"),
    (["play", "walk", "--steps", "1000000000"],
     f"--steps must be at most {play_cli.MAX_STEPS} walking steps, got 1000000000"),
    (["play", "walk", "--control-hz", "0"], "--control-hz must be > 0, got 0.0"),
    (["play", "walk", "--control-hz", "nan"], "--control-hz must be a finite number in (0, 10000] Hz, got nan"),
    (["play", "walk", "--control-hz", "1e9"], "--control-hz must be at most 10000 Hz, got 1000000000.0"),
    (["play", "walk", "--gain-scale", "nan"], "--gain-scale must be a finite number in (0, 20], got nan"),
    (["play", "walk", "--gain-scale", "0"], "--gain-scale must be > 0, got 0.0"),
    (["play", "walk", "--friction-scale", "inf"], "--friction-scale must be a finite number in (0, 20], got inf"),
    (["play", "walk", "--friction-scale", "1e6"], "--friction-scale must be at most 20, got 1000000.0"),
    (["play", "walk", "--timestep", "0"], "--timestep must be >= 0.0001, got 0.0"),
    (["play", "walk", "--timestep=-inf"], "--timestep must be a finite number in [0.0001, 0.02] s, got -inf"),
    (["bench", "--batch", "0"], "--batch must be >= 1, got 0"),
    (["bench", "--batch", "1000000000"], f"--batch must be at most {bench_cli.MAX_BATCH} rollouts, got 1000000000"),
    (["bench", "--seconds", "nan"], "--seconds must be a finite number in (0, 3600] s, got nan"),
    (["bench", "--seconds", "1e9"], "--seconds must be at most 3600 s (1 h), got 1000000000.0"),
    (["bench", "--gain-scale", "inf"], "--gain-scale must be a finite number in (0, 20], got inf"),
    (["view", "x.csv", "--save", "x.rrd", "--robot-scale", "0"], "--robot-scale must be > 0, got 0.0"),
    (["view", "x.csv", "--save", "x.rrd", "--robot-scale", "inf"],
     f"--robot-scale must be a finite number in (0, {view_cli.MAX_ROBOT_SCALE:g}] times, got inf"),
    (["view", "x.csv", "--save", "x.rrd", "--robot-scale", "1e9"],
     "--robot-scale must be at most 100 times, got 1000000000.0"),
    (["view", "x.csv", "--save", "x.rrd", "--robot-offset", "nan"],
     "--robot-offset must be a finite number in [-100, 100] m, got nan"),
    (["view", "x.csv", "--save", "x.rrd", "--robot-offset", "1e6"],
     "--robot-offset must be at most 100 m, got 1000000.0"),
    (["view", "x.csv", "--save", "x.rrd", "--seconds", "-1"], "--seconds must be > 0, got -1.0"),
    (["view", "x.csv", "--save", "x.rrd", "--seconds", "1e12"],
     f"--seconds must be at most {H:g} s (6 h), got 1000000000000.0"),
    (["render", "walk", "--out", "w.mp4", "--seconds", "nan"],
     f"--seconds must be a finite number in (0, {H:g}] s, got nan"),
    (["render", "walk", "--out", "w.mp4", "--seconds", "1e12"],
     f"--seconds must be at most {H:g} s (6 h), got 1000000000000.0"),
    (["render", "walk", "--out", "w.mp4", "--frames", "0"], "--frames must be >= 1, got 0"),
    (["render", "walk", "--out", "w.mp4", "--frames", "1000"],
     f"--frames must be at most {render_cli.MAX_FRAMES} frames, got 1000"),
    (["render", "walk", "--out", "w.mp4", "--fps", "0"], "--fps must be > 0, got 0.0"),
    (["render", "walk", "--out", "w.mp4", "--fps", "inf"],
     "--fps must be a finite number in (0, 1000] frames/s, got inf"),
    (["render", "walk", "--out", "w.mp4", "--width", "100000"],
     f"--width must be at most {render_cli.MAX_PIXELS} pixels, got 100000"),
    (["render", "walk", "--out", "w.mp4", "--height", "8"], "--height must be >= 16, got 8"),
    (["render", "walk", "--out", "w.mp4", "--control-hz", "nan"],
     "--control-hz must be a finite number in (0, 10000] Hz, got nan"),
    (["export", "no-such-run", "--out", "w.json", "--check-step-ms", "nan"],
     "--check-step-ms: must be in (0, 10] ms, got nan"),
    (["export", "no-such-run", "--out", "w.json", "--check-step-ms", "1e9"],
     "--check-step-ms: must be in (0, 10] ms, got 1000000000.0"),
]


@pytest.mark.parametrize("argv,message", NUMERIC, ids=[" ".join(a[:1] + a[-2:]) for a, _ in NUMERIC])
def test_numeric_options_are_checked_in_one_line(argv, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    assert capsys.readouterr().err == f"error: {message}\n"
    assert list(tmp_path.iterdir()) == []  # refused before any output


def test_no_simulation_takes_a_length_that_is_not_a_number_or_too_long():
    physics = robot.PhysicsConfig()
    for seconds, message in ((float("nan"), "a simulation must last a finite number of seconds, got nan"),
                             (float("inf"), "a simulation must last a finite number of seconds, got inf"),
                             (1e7, f"a simulation of 1e+07 s is longer than the {H:g} s (6 h) one may last")):
        with pytest.raises(ConfigError) as err:
            rollout.RolloutSpec.from_seconds(seconds, physics)
        assert str(err.value) == message
    fast = robot.PhysicsConfig(timestep=1e-4, control_hz=10_000.0)
    with pytest.raises(ConfigError, match=r"^a simulation of 3600 s at 10000 Hz is 36000000 servo updates, more "
                                          rf"than the {resources.SIM_MAX_CONTROL_STEPS} one may have$"):
        rollout.RolloutSpec.from_seconds(3600.0, fast)
    assert rollout.RolloutSpec.from_seconds(H, physics).num_control_steps == resources.SIM_MAX_CONTROL_STEPS


@pytest.mark.parametrize("physics,message", [
    ("friction_scale: .nan", "physics.friction_scale must be a finite number, got nan"),
    ("gain_scale: .inf", "physics.gain_scale must be a finite number, got inf"),
    ("control_hz: 0", "physics.control_hz must be > 0, got 0.0"),
])
def test_physics_of_a_config_file_is_finite(tmp_path, capsys, physics, message):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(f"physics:\n  {physics}\n")
    assert cli.main(["play", "walk", "--config", str(cfg)]) == 2
    assert one_error_line(capsys) == f"error: {cfg}: {message}"


# ------------------------------------------------------------------------------------------------
# config sizes


@pytest.mark.parametrize("overrides,message", [
    (["learning.num_updates=1000000000"], "learning.num_updates: must be at most 10000, got 1000000000"),
    (["learning.num_policies=100000000"], "learning.num_policies: must be at most 10000000, got 100000000"),
    (["sweep.runs_per_weight=100000"], "sweep.runs_per_weight: must be at most 1000, got 100000"),
    (["sweep.baseline_fit_updates=100000"], "sweep.baseline_fit_updates: must be at most 10000, got 100000"),
    (["sweep.baseline_fit_policies=100000000"],
     "sweep.baseline_fit_policies: must be at most 10000000, got 100000000"),
    (["trial.walking_steps=1000000"], "trial.walking_steps: must be at most 1000, got 1000000"),
    (["chunks=100000"], "chunks: must be at most 4096, got 100000"),
    (["devices=100000"], "devices: must be at most 4096, got 100000"),
    (["sweep.w_s=[0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0]", "sweep.runs_per_weight=1000",
      "sweep.baseline=true"],
     "sweep: 12000 runs (11 w_s + 0 controls + baseline, x 1000 runs_per_weight), more than the 10000 a "
     "launch may have"),
    (["sweep.w_s=[0.0, 1.0]", "sweep.runs_per_weight=1000", "sweep.baseline=false", "learning.num_updates=10000"],
     "learning.num_updates: 2000 runs x 10000 updates = 20000000, more than the 10000000 run-updates a "
     "launch may hold"),
])
def test_config_sizes_are_bounded(overrides, message):
    with pytest.raises(ConfigError) as err:
        config.load(QUICK, overrides)
    assert str(err.value) == message


def test_config_sizes_at_the_limit_are_accepted():
    cfg = config.load(QUICK, ["learning.num_updates=10000", "sweep.runs_per_weight=10", "trial.walking_steps=1000"])
    assert (cfg.learning.num_updates, cfg.trial.walking_steps) == (10000, 1000)


def test_train_refuses_a_huge_config_before_making_anything(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["train", str(QUICK), "--out", str(out), "--set", "learning.num_updates=1000000000"]) == 2
    assert one_error_line(capsys) == "error: learning.num_updates: must be at most 10000, got 1000000000"
    assert not out.exists()


# ------------------------------------------------------------------------------------------------
# motion files: a loop's period and the last via-point's time are bounded


def test_motion_lengths_are_bounded(tmp_path, capsys):
    joints = ["head_yaw"]
    cases = [
        (motion_text(period=1e7), "period: 10000000.0 s is longer than the 3600 s (1 h) a motion's cycle may last"),
        (motion_text(last=1e7), "viapoints[1].time: 10000000.0 s is later than the 3600 s (1 h) a motion may last"),
        (motion_text(last=3600001, unit="ms"),
         "viapoints[1].time: 3600001.0 ms is later than the 3600000 ms (1 h) a motion may last"),
    ]
    for i, (text, message) in enumerate(cases):
        f = tmp_path / f"m{i}.yaml"
        f.write_text(text)
        with pytest.raises(InputFileError) as err:
            viapoint_files.load(f, joints)
        assert str(err.value) == f"{f}: {message}"
    assert cli.main(["play", str(tmp_path / "m0.yaml")]) == 2
    assert one_error_line(capsys) == f"error: {tmp_path / 'm0.yaml'}: {cases[0][1]}"
    ok = tmp_path / "ok.yaml"
    ok.write_text(motion_text(last=3599.0, period=3600.0))
    assert float(viapoint_files.load(ok, joints).period) == 3600.0


# ------------------------------------------------------------------------------------------------
# parsers fail cleanly

NESTED = "nested too deeply (more levels of lists or mappings than the parser can follow)"
HUGE = "an integer of 5000 digits, over the 4300 digits a number may have"


@pytest.fixture
def bad_files(tmp_path):
    files = {
        "deep.yaml": "joints: " + "[" * 5000 + "]" * 5000 + "\n",
        "deep.json": '{"joints": ' + "[" * 100_000 + "]" * 100_000 + "}",
        "huge.yaml": "joints: [head_yaw]\nviapoints:\n  - {time: 0, angles: [" + "7" * 5000 + "]}\n",
        "huge.json": '{"joints": ["head_yaw"], "viapoints": [{"time": 0, "angles": [' + "7" * 5000 + "]}]}",
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    return tmp_path


@pytest.mark.parametrize("name,reason", [("deep.yaml", f"invalid YAML: {NESTED}"),
                                         ("deep.json", f"invalid JSON: {NESTED}"),
                                         ("huge.yaml", f"invalid YAML: {HUGE}"),
                                         ("huge.json", f"invalid JSON: {HUGE}")])
def test_motion_file_parser_failures_are_one_line(bad_files, capsys, name, reason):
    path = bad_files / name
    with pytest.raises(InputFileError) as err:
        viapoint_files.load(path, ["head_yaw"])
    assert str(err.value) == f"{path}: {reason}"
    assert cli.main(["play", str(path)]) == 2
    assert one_error_line(capsys) == f"error: {path}: {reason}"


def test_config_parser_failures_are_one_line(bad_files, capsys):
    deep, huge = bad_files / "deep.yaml", bad_files / "seed.yaml"
    huge.write_text("seed: " + "1" * 5000 + "\n")
    for path, reason in ((deep, NESTED), (huge, HUGE)):
        with pytest.raises(ConfigError) as err:
            config.load(path)
        assert str(err.value) == f"{path}: not valid YAML: {reason}"
        assert cli.main(["train", str(path), "--out", str(bad_files / "run")]) == 2
        assert one_error_line(capsys) == f"error: {path}: not valid YAML: {reason}"
        assert cli.main(["play", "walk", "--config", str(path)]) == 2  # the physics: section's reader
        assert one_error_line(capsys) == f"error: {path}: not valid YAML: {reason}"
    with pytest.raises(ConfigError) as err:
        config.load(QUICK, ["seed=" + "1" * 5000])
    assert str(err.value) == f"--set seed: not a valid value: {HUGE}"
    assert not (bad_files / "run").exists()


def test_metrics_parser_failures_are_one_line(tmp_path):
    (tmp_path / "metrics.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(rundir.RunDirError) as err:
        rundir.read_metrics(tmp_path)
    assert str(err.value) == f"{tmp_path / 'metrics.json'}: not valid JSON: {NESTED}"


# ------------------------------------------------------------------------------------------------
# one error style: argparse's refusals, and merge keys in configs


@pytest.mark.parametrize("argv,start", [
    (["segment", "x.csv", "--format", "kinect3"], "error: argument --format: invalid choice: 'kinect3' (choose from "),
    (["play", "walk", "--steps", "ten"], "error: argument --steps: invalid int value: 'ten'"),
    (["play"], "error: the following arguments are required: motion"),
    (["no-such-command"], "error: argument COMMAND: invalid choice: 'no-such-command'"),
    (["play", "walk", "--no-such-option"], "error: unrecognized arguments: --no-such-option"),
])
def test_argparse_refusals_are_one_line(argv, start, capsys):
    assert cli.main(argv) == 2
    line = one_error_line(capsys)
    assert line.startswith(start) and line.endswith(" --help)"), line


def test_help_still_exits_0(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["play", "--help"])
    assert exc.value.code == 0 and "usage:" in capsys.readouterr().out


def test_config_merge_keys(tmp_path):
    f = tmp_path / "merge.yaml"
    f.write_text("x-small: &small\n  num_policies: 4\n  num_updates: 2\n"
                 "learning:\n  <<: *small\n  num_updates: 3\n")
    cfg = config.load(f)
    assert (cfg.learning.num_policies, cfg.learning.num_updates) == (4, 3)  # the section's own key wins
    assert "x-small" not in config.dump(cfg)
    twice = tmp_path / "twice.yaml"
    twice.write_text("x-a: &a {num_policies: 4}\nlearning:\n  <<: *a\n  num_updates: 3\n  num_updates: 5\n")
    with pytest.raises(ConfigError, match=r"twice.yaml:5: not valid YAML: duplicate key 'num_updates' \(also line 4\)"):
        config.load(twice)
    base = tmp_path / "base.yaml"
    base.write_text("base: &b {num_policies: 4}\nlearning:\n  <<: *b\n")
    with pytest.raises(ConfigError) as err:
        config.load(base)
    assert str(err.value).startswith("base: unknown key (known: seed, ")
    assert str(err.value).endswith("; a mapping that sections merge in with '<<' goes under a key starting "
                                   "with 'x-', e.g. x-base")


def test_motion_merge_keys(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text("joints: [head_yaw]\nviapoints:\n  - &v {time: 0, angles: [0]}\n  - {<<: *v, time: 1}\n")
    v = viapoint_files.load(f, ["head_yaw"])
    assert list(v.times) == [0.0, 1.0]
