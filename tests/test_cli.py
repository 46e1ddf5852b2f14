"""The command-line package: one registration pattern, --version, config keys in --help,
packaged configs by name, the --set list message, one error hierarchy; and where package data lives."""

from __future__ import annotations

import argparse
import dataclasses
import re
from pathlib import Path

import pytest

import mjx_imitation
from mjx_imitation import cli, config, export, package_data, robot
from mjx_imitation.cli import _common
from mjx_imitation.cli import train as train_cli
from mjx_imitation.errors import ConfigError, MjxImitationError, UsageError

PROJECT_ROOT = Path(__file__).resolve().parents[1]


def _subparsers(parser) -> argparse._SubParsersAction:
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))


def test_every_subcommand_registers_the_same_way():
    choices = _subparsers(cli.build_parser()).choices
    assert list(choices) == [c.NAME for c in cli.COMMANDS]
    for command in cli.COMMANDS:
        assert callable(command.add_parser) and callable(command.run)
        assert choices[command.NAME].get_default("func") is command.run, command.NAME


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"mjx-imitation {mjx_imitation.__version__}\n"


def test_usage_error_is_one_line_exit_2(capsys):
    assert issubclass(UsageError, MjxImitationError)
    assert cli.main(["play", "walk", "--steps", "0"]) == 2
    assert capsys.readouterr().err == "error: --steps must be >= 1, got 0\n"
    assert cli.main(["train", "quick", "--out", "unused", "--devices", "two"]) == 2
    assert capsys.readouterr().err == "error: --devices: expected a number or 'all', got 'two'\n"


def _leaves(obj, prefix=""):
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            yield from _leaves(value, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", value


def test_train_help_lists_every_config_key():
    text = _subparsers(cli.build_parser()).choices["train"].format_help()
    keys = [m.group(1) for m in re.finditer(r"^  ([a-z_.]+) = ", text, re.MULTILINE)]
    assert keys == [k for k, _ in _leaves(config.TrainConfig())]
    assert "  learning.num_policies = 100 " in text and "M, perturbed via-point sets per update" in text
    assert "  sweep.baseline = true " in text
    assert "  physics.timestep = 0.005 " in text and "physics step (s)" in text


def test_field_docs_take_the_first_clause_outside_parentheses():
    @dataclasses.dataclass
    class Example:
        """Doc.

        a: first (see Eq. 10: one. two) then. More text.
        b, c: shared; rest
          continued.
        """

        a: int = 1
        b: int = 2
        c: int = 3

    assert train_cli._field_docs(Example) == {"a": "first (see Eq. 10: one. two) then", "b": "shared",
                                              "c": "shared"}


def test_set_comma_list_says_brackets():
    with pytest.raises(ConfigError) as exc:
        config.load(None, ["sweep.w_s=0.5,0.6"])
    assert str(exc.value) == ("sweep.w_s: expected a list, got '0.5,0.6'; a list is written in "
                              "brackets, e.g. sweep.w_s=[0.5,0.6]")
    assert config.load(None, ["sweep.w_s=[0.5,0.6]"]).sweep.w_s == (0.5, 0.6)


def test_train_config_by_name(tmp_path, monkeypatch):
    names = package_data.config_names()
    assert {"paper", "quick"} <= set(names) and not {"physics", "servo_map"} & set(names)
    assert train_cli.config_source("quick") == package_data.configs_dir() / "quick.yaml"
    assert train_cli.config_source("configs/quick.yaml") == Path("configs/quick.yaml")
    with pytest.raises(ConfigError) as exc:
        train_cli.config_source("quik")
    assert str(exc.value) == f"quik: no such config file (and no packaged config of that name: {', '.join(names)})"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "quick").write_text("seed: 1\n")  # a file of that name here wins
    assert train_cli.config_source("quick") == Path("quick")


def test_plural():
    assert [_common.plural(n, "run") for n in (0, 1, 2)] == ["0 runs", "1 run", "2 runs"]
    assert _common.plural(1, "update") == "1 update" and _common.plural(3, "segment") == "3 segments"


def test_package_data_lives_in_the_package():
    pkg = Path(mjx_imitation.__file__).parent
    assert robot.ROBOT_XML == pkg / "assets" / "robot.xml" and robot.ROBOT_XML.is_file()
    assert robot.MOTIONS_DIR == pkg / "assets" / "motions"
    assert {p.stem for p in robot.MOTIONS_DIR.glob("*.yaml")} >= {"stand", "walk", "bow", "wave_right", "wave_left"}
    assert export.DEFAULT_SERVO_MAP == pkg / "configs" / "servo_map.yaml"
    # The checkout's top-level folders are the same files (README commands use configs/...).
    if (PROJECT_ROOT / "mjx_imitation") == pkg:
        assert (PROJECT_ROOT / "assets").resolve() == (pkg / "assets").resolve()
        assert (PROJECT_ROOT / "configs" / "quick.yaml").resolve() == (pkg / "configs" / "quick.yaml").resolve()


@pytest.mark.parametrize("quiet", [False, True])
def test_train_quiet_drops_the_progress_lines(tmp_path, monkeypatch, capsys, quiet):
    from mjx_imitation import train

    def fake_train(source, out, *, overrides=(), resume=False, log=train._no_log, **kw):
        log("compiling the learning update (2 runs x 4 trials of 1 step; once per launch) ...")
        log("[learn   2/3]   1.00 s  ETA 2 s  via-points of update 1:  w_S=0.0: D 0.010 S 0.500 falls 0")
        log("warning: something to know")
        return {}

    monkeypatch.setattr(train, "train", fake_train)
    out = tmp_path / "run"
    argv = ["train", "quick", "--out", str(out), "--no-report"] + (["--quiet"] if quiet else [])
    assert cli.main(argv) == 0
    captured = capsys.readouterr()
    assert captured.out.endswith(f"run directory: {out} (metrics.json, checkpoints/)\n")
    if quiet:
        assert captured.out == f"run directory: {out} (metrics.json, checkpoints/)\n"
        assert captured.err == "warning: something to know\n"  # warnings (and errors) still shown
    else:
        assert "compiling the learning update" in captured.out and "ETA 2 s" in captured.out
        assert "warning: something to know" in captured.out


# --------------------------------------------------------------------------------------------
# train --rerun SINK: the live recording (its content against `view DIR`: tests/test_viz.py)

TINY = ["sweep.w_s=[0.0, 1.0]", "sweep.runs_per_weight=1", "sweep.baseline=false",
        "learning.num_policies=3", "learning.num_updates=3", "trial.walking_steps=1", "checkpoint_every=1"]


def _train_argv(out, *extra) -> list[str]:
    return (["train", "quick", "--out", str(out), "--no-report", "--quiet"]
            + [a for s in TINY for a in ("--set", s)] + list(extra))


@pytest.fixture(scope="module")
def programs():
    from mjx_imitation import train

    return train.Programs()  # the tiny update compiled once for this file's launches


def _shared(monkeypatch, programs, interrupt_after: int | None = None):
    """train.train as the CLI calls it, with this file's compiled programs; ``interrupt_after``:
    Ctrl-C after that learning update (as train's own resume test does)."""
    from mjx_imitation import train

    original = train.train

    def launch(*a, progress_fn=None, **kw):
        if interrupt_after is not None:
            given = progress_fn

            def progress_fn(info):
                if given is not None:
                    given(info)
                if info["phase"] == "learn" and info["update"] == interrupt_after:
                    raise KeyboardInterrupt

        return original(*a, progress_fn=progress_fn, programs=programs, **kw)

    monkeypatch.setattr(train, "train", launch)


def _curve_rows(rrd, root: str) -> dict[str, list]:
    from mjx_imitation import viz

    s = viz.summarize_rrd(rrd)
    return {k[len(root) + 8:]: s[k]["times"][viz.UPDATE_TIMELINE]
            for k in s if k.startswith(f"{root}/curves/")}


def test_train_rerun_streams_the_run_and_changes_no_metric(tmp_path, monkeypatch, capsys, programs):
    """The same tiny launch without and with --rerun save:FILE: metrics.json's per_run, final and
    via-points are identical; the recording has one row per learning update per curve and group
    (the final trial at U = 3), the best walks, and a blueprint that opens on `update`."""
    pytest.importorskip("rerun")
    import json

    from mjx_imitation import viz

    _shared(monkeypatch, programs)
    plain, live, rrd = tmp_path / "plain", tmp_path / "live", tmp_path / "live.rrd"
    assert cli.main(_train_argv(plain)) == 0
    assert cli.main(_train_argv(live, "--rerun", f"save:{rrd}")) == 0
    out = capsys.readouterr().out
    assert f"rerun recording: {rrd}\n" in out
    a, b = (json.loads((d / "metrics.json").read_text()) for d in (plain, live))
    for key in ("per_run", "final", "viapoints", "completed_updates", "runs", "groups"):
        assert a[key] == b[key], key
    rows = _curve_rows(rrd, "/live")
    trial = [0, 1, 2, 3]
    assert rows == {f"{c}/{g}": ([0, 1, 2] if c == "falls_per_trial" else trial)
                    for c in ("distance", "falls_per_trial", "e_m", "similarity")
                    for g in ("w_S_0.0", "w_S_1.0")}
    s = viz.summarize_rrd(rrd)
    for g in ("w_S_0.0", "w_S_1.0"):
        assert s[f"/live/walks/{g}/info"]["rows"] == 1
        assert viz.SIM_TIMELINE in s[f"/live/walks/{g}/robot/bodies/torso"]["timelines"]
        # checkpoint_every = 1: the best walk after each of the 3 learning updates
        torso = s[f"/live/checkpoint_walks/{g}/robot/bodies/torso"]
        assert torso["timelines"] == [viz.CHECKPOINT_WALK_TIMELINE] and torso["rows"] > 0
    assert s["/live/checkpoint_walks/info"]["rows"] == 3
    assert s["__blueprints__"]["count"] == 1
    assert not list(tmp_path.glob(".*partial*"))
    # --rerun-walks end: the same recording without the checkpoints' walks
    end, rrd_end = tmp_path / "end", tmp_path / "end.rrd"
    assert cli.main(_train_argv(end, "--rerun", f"save:{rrd_end}", "--rerun-walks", "end")) == 0
    s_end = viz.summarize_rrd(rrd_end)
    assert not any("/checkpoint_walks" in k for k in s_end)
    assert s_end["/end/walks/w_S_0.0/info"]["rows"] == 1


def test_train_rerun_interrupted_leaves_a_complete_rrd(tmp_path, monkeypatch, capsys, programs):
    """Ctrl-C after learning update 2 of 3: exit 130, the run saved at its checkpoint, and the
    .rrd complete (readable, footer written) with updates 0 and 1 and the checkpoint's walks."""
    pytest.importorskip("rerun")
    from mjx_imitation import viz

    _shared(monkeypatch, programs, interrupt_after=2)
    rrd = tmp_path / "cut.rrd"
    assert cli.main(_train_argv(tmp_path / "cut", "--rerun", f"save:{rrd}")) == 130
    assert capsys.readouterr().err.endswith("interrupted\n")
    rows = _curve_rows(rrd, "/cut")
    assert rows and all(v == [0, 1] for v in rows.values()), rows
    s = viz.summarize_rrd(rrd)
    assert all(s[f"/cut/walks/{g}/info"]["rows"] == 1 for g in ("w_S_0.0", "w_S_1.0"))
    assert not list(tmp_path.glob(".*partial*"))


def test_train_on_a_terminal_draws_a_bar_and_changes_no_metric(tmp_path, monkeypatch, capsys, programs):
    """stderr an interactive terminal: the progress lines on stdout as always, a bar of the
    learning updates on stderr, erased at the end; metrics.json as without it. With --quiet, or
    in CI, no bar."""
    import io
    import json
    import sys

    class Tty(io.StringIO):
        def isatty(self):
            return True

    _shared(monkeypatch, programs)
    plain = tmp_path / "plain"
    assert cli.main([a for a in _train_argv(plain) if a != "--quiet"]) == 0
    lines = capsys.readouterr().out
    tty = Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.setenv("TERM", "xterm")
    barred = tmp_path / "barred"
    assert cli.main([a for a in _train_argv(barred) if a != "--quiet"]) == 0
    out = capsys.readouterr().out
    err = tty.getvalue()
    assert "\r\033[Klearn [" in err and all(f"] {u}/3" in err for u in (1, 2, 3))
    assert err.endswith("\r\033[K")
    learn = [x.split("]")[0] for x in lines.splitlines() if x.startswith("[learn")]
    assert len(learn) == 3
    assert [x.split("]")[0] for x in out.splitlines() if x.startswith("[learn")] == learn
    a, b = (json.loads((d / "metrics.json").read_text()) for d in (plain, barred))
    for key in ("per_run", "final", "viapoints"):
        assert a[key] == b[key], key
    quiet = Tty()
    monkeypatch.setattr(sys, "stderr", quiet)
    assert cli.main(_train_argv(tmp_path / "quiet")) == 0  # --quiet
    monkeypatch.setenv("CI", "true")
    assert cli.main([a for a in _train_argv(tmp_path / "ci") if a != "--quiet"]) == 0
    assert "learn [" not in quiet.getvalue()


@pytest.mark.parametrize("argv, message", [
    (["--rerun", "save"], "train: --rerun 'save': expected save:FILE.rrd, connect, connect:ADDR, serve or spawn"),
    (["--rerun", "show"], "train: --rerun 'show': expected save:FILE.rrd, connect, connect:ADDR, serve or spawn"),
    (["--rerun", "serve:9000"], "train: --rerun 'serve:9000': expected save:FILE.rrd, connect, connect:ADDR, serve or spawn"),
    (["--rerun", "serve", "--rerun", "serve"], "train: --rerun serve given twice (one of each kind; several kinds at once)"),
    (["--rerun", "save:{tmp}/x.txt"], "train: --rerun save expects a .rrd file name, got '{tmp}/x.txt'"),
    (["--rerun", "save:{out}/live.rrd"], "train: --rerun save:{out}/live.rrd lies inside the run directory {out}; write it outside, e.g. save:{out}.rrd"),
    (["--rerun", "connect:nowhere"], "train: --rerun connect expects PORT, HOST:PORT or rerun+http://HOST:PORT/proxy, got 'nowhere'"),
    (["--rerun-walks", "end"], "train: --rerun-walks needs --rerun SINK (it says when a streamed run replays its walks)"),
    (["--rerun", "spawn"], "train: --rerun spawn needs a display (no DISPLAY or WAYLAND_DISPLAY here); use --rerun save FILE.rrd and open it with `rerun FILE.rrd` elsewhere, or --rerun serve"),
])
def test_train_rerun_errors_are_one_line_before_any_work(tmp_path, monkeypatch, capsys, argv, message):
    pytest.importorskip("rerun")
    import sys

    from mjx_imitation import train

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setattr(train, "train", lambda *a, **k: pytest.fail("train started"))
    out = tmp_path / "run"
    argv = [a.format(tmp=tmp_path, out=out) for a in argv]
    assert cli.main(_train_argv(out, *argv)) == 2
    err = capsys.readouterr().err
    assert err == f"error: {message.format(tmp=tmp_path, out=out)}\n"
    assert not out.exists() and not list(tmp_path.iterdir())


def test_a_signal_waits_inside_the_collectors_callbacks():
    import gc
    import sys

    from mjx_imitation.cli._signals import must_wait

    seen = []

    def callback(phase, info):
        seen.append(must_wait(sys._getframe()))

    gc.callbacks.append(callback)
    try:
        gc.collect()
    finally:
        gc.callbacks.remove(callback)
    assert seen and all(seen)
    assert not must_wait(sys._getframe())


@pytest.mark.parametrize("delay_s", [0.3, 0.7, 1.2])
def test_ctrl_c_in_the_first_second_interrupts_the_command(tmp_path, delay_s):
    """Ctrl-C while the command loads and imports JAX (native extensions initialising, the import
    machinery's locks, JAX's garbage-collector callback, code built by eval): exit 130, one line
    `interrupted`, no output written."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from mjx_imitation import demonstrator as dm

    demo = tmp_path / "demo.csv"
    dm.write(demo, dm.demonstrate([dm.Segment("stand", 3.0)], seed=1))
    out = tmp_path / "out.json"
    env = dict(os.environ, JAX_PLATFORMS="cpu")

    def as_from_a_terminal():  # SIGINT deliverable, whatever this test process inherited
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})

    proc = subprocess.Popen([sys.executable, "-m", "mjx_imitation", "segment", str(demo), "--json", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=as_from_a_terminal)
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    try:  # a library that swallows it on its own (not the gc callback) gets a second Ctrl-C; on a
        # loaded machine the interrupted command may need a few seconds to exit on its own
        _, err = proc.communicate(timeout=5.0)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.endswith("interrupted\n") and "Traceback" not in err, err
    assert not out.exists()
