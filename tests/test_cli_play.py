"""The play and bench commands as a user runs them: JSON fields, exit codes, error lines."""

import json
import subprocess
import sys

import pytest

from mjx_imitation import bench, cli


def _run(*args):
    return subprocess.run([sys.executable, "-m", "mjx_imitation.cli", *args], capture_output=True, text=True)


def test_play_json_fields(tmp_path):
    out = tmp_path / "walk.json"
    proc = _run("play", "walk", "--engine", "mujoco", "--steps", "4", "--json", str(out))
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    assert json.loads(proc.stdout) == result  # stdout is pure JSON (MJX's import chatter is hidden)
    for key in ("motion", "engine", "sim_seconds", "distance_m", "heading_deg", "fell", "steps"):
        assert key in result
    assert result["motion"] == "walk" and result["engine"] == "mujoco"
    assert result["steps"] == 4 and result["fell"] is False and result["sim_seconds"] == pytest.approx(2.0)


def test_play_a_viapoint_file_path(tmp_path):
    f = tmp_path / "crouch.yaml"
    f.write_text("joints: [left_knee_pitch, right_knee_pitch]\nviapoints:\n  - {time: 0, angles: [10, 10]}\n"
                 "  - {time: 1, angles: [30, 30]}\n")
    proc = _run("play", str(f), "--engine", "mujoco", "--seconds", "1.5")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["motion"] == "crouch"


@pytest.mark.parametrize(
    "content,message",
    [
        ("joints: [nope]\nviapoints:\n  - {time: 0, angles: [1]}\n", "joints[0]: unknown joint 'nope'"),
        ("joints: [left_knee_pitch]\n", "viapoints"),
        ("joints: [left_knee_pitch]\nviapoints:\n  - {time: 0, angles: [170]}\n", "outside joint range"),
        ("joints: [left_knee_pitch]\nviapoints:\n  - {time: 1, angles: [1]}\n  - {time: 0.5, angles: [2]}\n",
         "viapoints[1].time"),
        ("joints: [left_knee_pitch]\nviapoints:\n  - {time: 0, angles: [.nan]}\n", "viapoints[0].angles[0]"),
    ],
)
def test_play_bad_viapoint_file_is_one_error_line(tmp_path, content, message):
    f = tmp_path / "bad.yaml"
    f.write_text(content)
    proc = _run("play", str(f), "--engine", "mujoco")
    assert proc.returncode == 2
    assert proc.stderr.startswith(f"error: {f}"), proc.stderr
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""


def test_play_unknown_motion():
    proc = _run("play", "moonwalk", "--engine", "mujoco")
    assert proc.returncode == 2
    assert "not a via-point file and not a repertoire motion (known: stand, walk, bow, wave_right, wave_left, wave_left_sweep, wave_right_sweep)" in proc.stderr


def test_play_bad_arguments():
    assert _run("play", "walk", "--steps", "0").returncode == 2
    assert _run("play", "walk", "--steps", "2", "--seconds", "1").returncode == 2


def test_every_subcommand_has_help():
    parser = cli.build_parser()
    for name in parser._subparsers._group_actions[0].choices:
        proc = _run(name, "--help")
        assert proc.returncode == 0 and "usage:" in proc.stdout, name


def test_bench_reports_all_three_throughputs():
    heard = []
    result = bench.run(batch=2, seconds=0.04, progress=heard.append)
    # what is compiled is said before it compiles; the next phase gets its (guessed) ETA
    assert heard[1] == "  playback: compiling the batched rollout, then timing it (3 calls) ..."
    assert "(compile + first call " in heard[2]
    assert heard[3].startswith("  mjx.step: compiling and timing, ETA ~")
    assert heard[5].startswith("  mujoco C rollout: 2 rollouts twice on ")
    for key in ("device", "batch", "mjx_step_sps", "playback_sps", "mujoco_c_sps"):
        assert key in result
    assert result["batch"] == 2
    assert result["mjx_step_sps"] > 0 and result["playback_sps"] > 0 and result["mujoco_c_sps"] > 0


def test_play_quiet_says_nothing_on_stderr():
    proc = _run("play", "walk", "--engine", "mujoco", "--steps", "1", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert json.loads(proc.stdout)["engine"] == "mujoco"


def test_mjx_rollout_compile_notice_once(monkeypatch):
    import jax
    import jax.numpy as jnp

    from mjx_imitation import playback

    programs = playback.Programs()
    monkeypatch.setattr(programs, "jitted_rollout", lambda physics, spec: jax.jit(lambda v: {"x": v["a"] * 2}))
    heard = []
    out = programs.run_rollout("physics", "spec", {"a": jnp.ones(3)}, heard.append)
    assert out["x"].tolist() == [2.0, 2.0, 2.0]
    assert heard[0] == "compiling the MJX rollout (about a minute on CPU) ..."
    assert len(heard) == 2 and heard[1].startswith("compiled in ") and heard[1].endswith(" s")
    programs.run_rollout("physics", "spec", {"a": jnp.zeros(3)}, heard.append)  # compiled: silent
    assert len(heard) == 2
    programs.run_rollout("physics", "spec", {"a": jnp.zeros(4)}, heard.append)  # another shape compiles
    assert len(heard) == 4
