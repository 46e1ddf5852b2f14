"""Each case of the reliability list, kept: run directories that are not runs, corrupt
checkpoints, resource bounds, values accepted silently, one-line errors for bad output paths, a
failed launch that leaves nothing behind, the lock and SIGTERM (the checkpoint files' own checks, a
checkpoint older than files.sha256 and Ctrl-C on the command line: tests/test_quiet_recovery.py).

The launches share one tiny program (1 run, M = 2, 2 updates of 1 walking step, a checkpoint
after each), compiled once for the module. The slower cases (kills at several moments in a
subprocess, every bad output path of every command) are in scripts/reliability.py.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

from conftest import PROJECT_ROOT
from mjx_imitation import cli, config, export, mocap, resources, rundir, train, viapoint_files
from mjx_imitation.cli import _common
from mjx_imitation.errors import ConfigError, InputFileError, InputWarning
from mjx_imitation.skeleton import JOINT_NAMES

QUICK = PROJECT_ROOT / "configs" / "quick.yaml"
TINY = ["sweep.w_s=[0.0]", "sweep.runs_per_weight=1", "sweep.baseline=false", "learning.num_policies=2",
        "learning.num_updates=2", "trial.walking_steps=1", "checkpoint_every=1"]
PROGRAMS = train.Programs()


def launch(out, *more, resume=False, **kw):
    return train.train(QUICK, out, overrides=TINY + list(more), resume=resume, programs=PROGRAMS,
                       log=kw.pop("log", lambda m: None), **kw)


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


def learned(run_dir) -> tuple:
    """What a run learned and measured, as metrics.json has it (NaN written as null)."""
    doc = json.loads((run_dir / "metrics.json").read_text())
    return doc["per_run"], doc["final"], doc["viapoints"]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """An uninterrupted tiny run: checkpoints 1 and 2, metrics.json with the final trial."""
    out = tmp_path_factory.mktemp("rel") / "run"
    return out, launch(out)


def copy_run(finished, tmp_path, name="copy"):
    out = tmp_path / name
    shutil.copytree(finished[0], out)
    return out


# ------------------------------------------------------------------------------------------------
# 1. an existing directory that is not a run is refused untouched


def test_directory_that_is_not_a_run_is_refused_untouched(tmp_path):
    out = tmp_path / "old"
    (out / "checkpoints" / "7").mkdir(parents=True)
    (out / "metrics.json").write_text("{}")
    (out / "report.md").write_text("mine")
    before = sorted((p.relative_to(out), p.stat().st_mtime_ns) for p in out.rglob("*"))
    with pytest.raises(ConfigError, match=r"old: not empty and not a training run \(no config.yaml; holds "
                                          r"checkpoints, metrics.json, report.md\)"):
        launch(out)
    assert sorted((p.relative_to(out), p.stat().st_mtime_ns) for p in out.rglob("*")) == before


def test_out_that_is_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    assert cli.main(["train", "quick", "--out", str(tmp_path / "f")]) == 2
    assert "f: exists and is not a directory" in one_error_line(capsys)
    assert cli.main(["train", "quick", "--out", str(tmp_path / "f" / "run")]) == 2
    assert "is not a directory" in one_error_line(capsys)
    assert (tmp_path / "f").read_text() == "x"


# ------------------------------------------------------------------------------------------------
# 6. a failed launch leaves the directory as it found it


def test_failed_launch_leaves_no_directory_behind(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("not a recording\n")
    out = tmp_path / "new" / "run"
    with pytest.raises(InputFileError, match="bad.csv"):
        launch(out, f"demo.path={bad}")
    assert not (tmp_path / "new").exists()  # made by the launch (with its parent): removed again
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputFileError):
        launch(empty, f"demo.path={bad}")
    assert empty.is_dir() and not any(empty.iterdir())  # found empty, left empty


# ------------------------------------------------------------------------------------------------
# 7. the lock and SIGTERM


def test_second_launch_on_a_locked_directory_fails_at_once(finished, tmp_path):
    out = copy_run(finished, tmp_path)
    before = (out / "metrics.json").read_bytes()
    with rundir.RunDir(out).lock():
        t0 = time.perf_counter()
        with pytest.raises(rundir.RunDirLockedError, match=rf"in use by another launch \(pid {os.getpid()},"):
            launch(out, resume=True)
        assert time.perf_counter() - t0 < 30
    assert (out / "metrics.json").read_bytes() == before


def test_sigterm_saves_like_sigint_and_the_resumed_run_ends_the_same(finished, tmp_path):
    """SIGTERM as ``mjx-imitation train`` takes it (cli._signals.terminations around train)."""
    from mjx_imitation.cli import _signals

    out = tmp_path / "term"
    previous = signal.getsignal(signal.SIGTERM)

    def term_after_first(info):
        if info["update"] == 1:
            os.kill(os.getpid(), signal.SIGTERM)

    with pytest.raises(_signals.Terminated):
        with _signals.terminations():
            launch(out, progress_fn=term_after_first)
    assert signal.getsignal(signal.SIGTERM) is previous  # the handler is put back
    assert sorted(p.name for p in (out / "checkpoints").iterdir() if p.name.isdigit()) == ["1"]
    launch(out, resume=True)
    assert learned(out) == learned(finished[0])


# ------------------------------------------------------------------------------------------------
# 2. a corrupt latest checkpoint is named and skipped


def _data_files(step_dir):
    return [p for p in (step_dir / "default").rglob("*") if p.is_file() and p.parent.name == "d"]


def _flip(p):
    b = bytearray(p.read_bytes())
    for i in range(len(b) // 3, len(b), 7):  # enough bytes that the content surely changes
        b[i] ^= 0xFF
    p.write_bytes(bytes(b))


def _swap_in_step_1(d):
    """Step 1's (valid) arrays under step 2's name: orbax restores them without a word."""
    shutil.rmtree(d / "default")
    shutil.copytree(d.parent / "1" / "default", d / "default")


CORRUPTIONS = {
    "manifest deleted": lambda d: (d / "default" / "manifest.ocdbt").unlink(),
    "data zeroed": lambda d: [p.write_bytes(bytes(p.stat().st_size)) for p in _data_files(d)],
    "bytes flipped": lambda d: [_flip(p) for p in _data_files(d) if "ocdbt.process_0" in str(p)],
    "index flipped": lambda d: [_flip(p) for p in _data_files(d) if "ocdbt.process_0" not in str(p)],
    "other valid data": _swap_in_step_1,  # orbax reads it: caught by files.sha256 and state.sha256
    "data missing": lambda d: [p.unlink() for p in _data_files(d)],
    "item missing": lambda d: shutil.rmtree(d / "default"),
}


@pytest.mark.parametrize("kind", list(CORRUPTIONS))
def test_corrupt_latest_checkpoint_is_skipped_by_restore_and_export(finished, tmp_path, kind):
    out = copy_run(finished, tmp_path)
    CORRUPTIONS[kind](out / "checkpoints" / "2")
    with pytest.warns(InputWarning, match=r"checkpoints/2: corrupt checkpoint skipped for checkpoint 1: "):
        run = rundir.restore(out)
    assert run.step == 1
    with pytest.raises(rundir.CorruptCheckpointError, match=r"checkpoints/2: "):
        rundir.restore(out, 2)  # asked for by name: an error, not a fallback
    with pytest.warns(InputWarning, match="corrupt checkpoint skipped"):
        assert rundir.load_checkpoint(out).step == 1


def test_every_checkpoint_corrupt_is_one_error(finished, tmp_path):
    out = copy_run(finished, tmp_path)
    for step in ("1", "2"):
        (out / "checkpoints" / step / "default" / "manifest.ocdbt").unlink()
    with pytest.raises(rundir.RunDirError, match=r"no intact checkpoint: 2: default/manifest.ocdbt missing; 1: "):
        rundir.restore(out)


def test_resume_skips_a_corrupt_checkpoint_and_ends_the_same(finished, tmp_path, capsys):
    out = copy_run(finished, tmp_path)
    (out / "metrics.json").unlink()
    CORRUPTIONS["other valid data"](out / "checkpoints" / "2")
    lines = []
    launch(out, resume=True, log=lines.append)
    assert any(re.search(r"checkpoints/2: corrupt checkpoint skipped for checkpoint 1: "
                         r".*(missing|differs from files.sha256).*"
                         r"moved to .*corrupt_checkpoints/2", m) for m in lines), lines
    assert learned(out) == learned(finished[0])
    assert (out / "corrupt_checkpoints" / "2").is_dir()  # set aside, not deleted


def test_view_skips_a_corrupt_checkpoint(finished, tmp_path, capsys):
    out = copy_run(finished, tmp_path)
    CORRUPTIONS["manifest deleted"](out / "checkpoints" / "2")
    rrd = tmp_path / "v.rrd"
    assert cli.main(["view", str(out), "--save", str(rrd), "--seconds", "0.1", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert re.search(r"^warning: .*checkpoints/2: corrupt checkpoint skipped for checkpoint 1: "
                     r"default/manifest.ocdbt missing",
                     err, re.M), err
    assert rrd.is_file() and not list(tmp_path.glob(".v.*"))


def test_truncated_demonstration_is_one_error_and_resume_rebuilds_it(finished, tmp_path):
    out = copy_run(finished, tmp_path)
    npz = out / "demonstration.npz"
    npz.write_bytes(npz.read_bytes()[:100])
    with pytest.raises(rundir.RunDirError, match=r"demonstration.npz: truncated or corrupt \(BadZipFile: "):
        rundir.RunDir(out).load_demonstration()
    lines = []
    launch(out, resume=True, log=lines.append)  # nothing left to do, but the demonstration is rebuilt
    assert any("demonstration.npz: truncated or corrupt" in m and "rebuilding" in m for m in lines)
    rebuilt, first = (rundir.RunDir(d).load_demonstration() for d in (out, finished[0]))
    assert np.array_equal(rebuilt.cycle, first.cycle) and rebuilt.period_s == first.period_s


# ------------------------------------------------------------------------------------------------
# 3. resources checked up front


def test_a_launch_that_cannot_fit_is_refused_before_compiling(tmp_path):
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"learning.num_policies=1000000: this launch needs about "
                                          r"[0-9.]+ GiB of memory \(1000001 rollouts at once x .* more than the"):
        launch(tmp_path / "big", "learning.num_policies=1000000")
    assert time.perf_counter() - t0 < 30
    assert not (tmp_path / "big").exists()


def test_memory_estimate_grows_with_the_batch_and_the_trial():
    def need(*more):
        return resources.launch_bytes(rundir.Setup.of(config.load(QUICK, TINY + list(more))))[0]

    base = need()
    assert need("learning.num_policies=200") > base
    assert need("trial.walking_steps=4") > base
    assert base < resources.available_bytes()[0]  # the tests' own launches fit
    setup = rundir.Setup.of(config.load(QUICK, TINY))
    with pytest.raises(ConfigError, match=r"bench --batch 100000000: about [0-9.]+ GiB of memory \(100000000 "
                                          r"rollouts x [0-9.]+ KiB each"):
        resources.check_rollouts(10**8, setup.model, setup.spec, "bench --batch 100000000")


def test_motion_and_recording_files_are_bounded(tmp_path):
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(resources.MOTION_FILE_MAX_BYTES + 1)  # sparse: no disk used
    with pytest.raises(InputFileError, match=r"big.yaml: 1048577 bytes, over the 1.0 MiB a via-point file may have"):
        viapoint_files.load(big, ["head_yaw"])
    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)
    with pytest.raises(InputFileError, match=r"pipe.yaml: is a pipe, not a via-point file"):
        viapoint_files.load(fifo, ["head_yaw"])
    with pytest.raises(InputFileError, match=r"/dev/zero: is a character device, not a motion capture file"):
        mocap.read("/dev/zero", "native")
    huge = tmp_path / "huge.csv"
    with open(huge, "wb") as f:
        f.truncate(resources.RECORDING_FILE_MAX_BYTES + 1)
    with pytest.raises(InputFileError, match=r"huge.csv: 1073741825 bytes, over the 1.0 GiB a motion capture file"):
        mocap.read(huge)


def test_segment_refuses_dev_zero_in_one_line(capsys):
    assert cli.main(["segment", "/dev/zero", "--format", "native"]) == 2
    assert "/dev/zero: is a character device" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------
# 4. accepted silently before, refused or reported now


@pytest.mark.parametrize("override,message", [
    ("learning.joints=[left_knee_pitch, right_knee_pitch, left_knee_pitch]",
     "learning.joints[2]: 'left_knee_pitch' is listed twice (also learning.joints[0])"),
    ("learning.viapoints=[0, 3, 3]", "learning.viapoints[2]: 3 is listed twice (also learning.viapoints[1])"),
    ("learning.epsilon_deg=.inf", "learning.epsilon_deg: expected a finite number, got inf"),
    ("learning.eta_deg=.nan", "learning.eta_deg: expected a finite number, got nan"),
    ("evaluation.distance_scale_m=.inf", "evaluation.distance_scale_m: expected a finite number, got inf"),
    ("evaluation.fall_penalty=.inf", "evaluation.fall_penalty: expected a finite number, got inf"),
    ("evaluation.fall_penalty_m=-.inf", "evaluation.fall_penalty_m: expected a finite number, got -inf"),
    ("physics.control_hz=.inf", "physics.control_hz: expected a finite number, got inf"),
    ("physics.gain_scale=.nan", "physics.gain_scale: expected a finite number, got nan"),
    ("sweep.baseline_fit_eta_deg=.inf", "sweep.baseline_fit_eta_deg: expected a finite number, got inf"),
    ("seed=99999999999999999999", "seed: must be an integer in [0, 2**31 - 1], got 99999999999999999999"),
    ("seed=-1", "seed: must be an integer in [0, 2**31 - 1], got -1"),
    ("learning.num_updates=4294967296", "learning.num_updates: must be an integer in [-2**31, 2**31 - 1]"),
])
def test_config_values_are_finite_and_unique(override, message):
    with pytest.raises(ConfigError) as err:
        config.load(QUICK, [override])
    assert message in str(err.value)


def test_config_files_refused_in_one_line(tmp_path):
    dup = tmp_path / "dup.yaml"
    dup.write_text("seed: 0\nlearning:\n  num_policies: 4\n  num_policies: 8\n")
    empty = tmp_path / "empty.yaml"
    empty.write_text("# nothing here\n")
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"seed: \xff\xfe\x00\n")
    cases = [
        (dup, f"{dup}:4: not valid YAML: duplicate key 'num_policies' (also line 3)"),
        (empty, f"{empty}: empty config; name configs/paper.yaml or configs/quick.yaml"),
        (binary, f"{binary}: not a text file (byte 0xff at offset 6 is not UTF-8)"),
        (tmp_path, f"{tmp_path}: is a directory, not a config file"),
        ("/dev/zero", "/dev/zero: not a regular file (expected a YAML config file)"),
    ]
    if os.path.exists("/proc/self/mem"):  # a regular file that cannot be read, even by root
        cases.append(("/proc/self/mem", "/proc/self/mem: cannot read the config file: "))
    for path, message in cases:
        with pytest.raises(ConfigError) as err:
            config.load(path)
        assert str(err.value).startswith(message), (path, str(err.value))


def test_negative_viapoint_time(tmp_path):
    f = tmp_path / "m.yaml"
    f.write_text("joints: [head_yaw]\nviapoints:\n  - {time: -0.5, angles: [0]}\n  - {time: 1, angles: [5]}\n")
    with pytest.raises(InputFileError, match=r"m.yaml: viapoints\[0\].time: -0.5 is negative \(times are >= 0\)"):
        viapoint_files.load(f, ["head_yaw"])


def standing(frames: int = 60, rate_hz: float = 30.0):
    """A person standing and swaying a little: (time [T], joints [T, 16, 3]) z up, metres."""
    pose = {"HIP_CENTER": (0, 0, 0.95), "SPINE": (0, 0.01, 1.15), "SHOULDER_CENTER": (0, 0, 1.42),
            "HEAD": (0, 0.02, 1.62), "SHOULDER_LEFT": (-0.18, 0, 1.40), "ELBOW_LEFT": (-0.21, 0, 1.12),
            "WRIST_LEFT": (-0.22, 0.02, 0.88), "SHOULDER_RIGHT": (0.18, 0, 1.40),
            "ELBOW_RIGHT": (0.21, 0, 1.12), "WRIST_RIGHT": (0.22, 0.02, 0.88), "HIP_LEFT": (-0.1, 0, 0.93),
            "KNEE_LEFT": (-0.1, 0.02, 0.5), "ANKLE_LEFT": (-0.1, 0, 0.08), "HIP_RIGHT": (0.1, 0, 0.93),
            "KNEE_RIGHT": (0.1, 0.02, 0.5), "ANKLE_RIGHT": (0.1, 0, 0.08)}
    t = np.arange(frames) / rate_hz
    joints = np.array([pose[n] for n in JOINT_NAMES], float)[None] + 0.02 * np.sin(t)[:, None, None]
    return t, joints


def read_warned(path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = mocap.read(path)
    return rec, [str(w.message) for w in caught if issubclass(w.category, InputWarning)]


def test_clock_that_jumps_back_is_counted_and_warned(tmp_path):
    t, joints = standing(90)
    t = np.concatenate([t[:60], t[30:60] - 0.5])  # the clock jumps back once, 30 frames lie before
    mocap.write_native(tmp_path / "jump.csv", t, np.concatenate([joints[:60], joints[:30]]))
    rec, warned = read_warned(tmp_path / "jump.csv")
    assert (rec.clock_jumps, rec.metadata["dropped_out_of_order"], len(rec)) == (1, 30, 60)
    assert rec.dropped_frames == 30
    assert warned == [f"{tmp_path / 'jump.csv'}: the clock jumps back once: 30 of 90 frames lie before an "
                      "earlier frame's time and were dropped"]
    mocap.write_native(tmp_path / "fine.csv", *standing(90))
    rec, warned = read_warned(tmp_path / "fine.csv")
    assert (rec.clock_jumps, rec.dropped_frames, rec.implausible_frames, warned) == (0, 0, 0, [])


@pytest.mark.parametrize("up,scale,kind", [("-z", 1.0, "upside down"), ("y", 1.0, "lying"),
                                           ("z", 0.01, "collapsed")])
def test_implausible_skeleton_is_counted_and_warned(tmp_path, up, scale, kind):
    t, joints = standing(60)
    path = tmp_path / "odd.csv"
    mocap.write_native(path, t, joints * scale, up=up)
    rec, warned = read_warned(path)
    assert rec.implausible_frames == 60
    assert rec.metadata["implausible"][kind.replace(" ", "_")] == 60
    assert warned == [f"{path}: 60 of 60 frames are not a person on their feet ({kind} 60); "
                      "check the up axis and the unit"]


# ------------------------------------------------------------------------------------------------
# 5. bad output paths: one line, exit 2, before the work, no partial file


def bad_paths(tmp_path, name):
    (tmp_path / "file").write_text("x")
    directory = tmp_path / ("dir" + os.path.splitext(name)[1])
    directory.mkdir(exist_ok=True)
    return {
        "under a file": (tmp_path / "file" / name, "is not a directory"),
        "a directory": (directory, "is a directory"),
        "/dev/full": ("/dev/full", "exists and is not a regular file"),
        "unwritable": (f"/proc/{name}", "cannot write in /proc"),
    }


@pytest.mark.parametrize("command", ["play", "export", "view"])
def test_bad_output_paths_are_one_line_before_the_work(tmp_path, capsys, command):
    option, name = {"play": ("--json", "o.json"), "export": ("--out", "o.json"), "view": ("--save", "o.rrd")}[command]
    for case, (path, message) in bad_paths(tmp_path, name).items():
        if command == "view" and case == "/dev/full":
            continue  # refused by its suffix first (below)
        argv = {"play": ["play", "walk", "--json", str(path)],
                "export": ["export", str(tmp_path / "no-such-run"), "--out", str(path)],
                "view": ["view", str(tmp_path / "no-such-file.csv"), "--save", str(path)]}[command]
        t0 = time.perf_counter()
        assert cli.main(argv) == 2, case
        line = one_error_line(capsys)
        assert f"{option} {path}: " in line and message in line, (case, line)
        assert time.perf_counter() - t0 < 5, case  # refused before playing, restoring or logging
    assert cli.main(["view", "x.csv", "--save", str(tmp_path / "v.png")]) == 2
    assert one_error_line(capsys).endswith("v.png: expected a file name ending in .rrd")


WRITE_PAST_A_LIMIT = """
import resource, signal, sys
from mjx_imitation import rundir
from mjx_imitation.cli import _common
from mjx_imitation.errors import OutputError
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # so a write past the limit fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, (100, resource.RLIM_INFINITY))
try:
    _common.write_json({"x": "y" * 1000}, sys.argv[1] + "/out.json")
except OutputError as err:
    print(err)
try:
    rundir.write_text_atomic(__import__("pathlib").Path(sys.argv[1]) / "walk.json", "z" * 1000)
except OSError as err:
    print(type(err).__name__, err.strerror)
"""


def test_write_failures_leave_no_partial_file(tmp_path):
    """A real failing write (RLIMIT_FSIZE: EFBIG past 100 bytes, in a subprocess): one line, no
    temporary left, for the JSON outputs and for export."""
    out = subprocess.run([sys.executable, "-c", WRITE_PAST_A_LIMIT, str(tmp_path)], capture_output=True,
                         text=True, timeout=300, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert out.stdout.splitlines() == [f"{tmp_path}/out.json: cannot write: File too large",
                                       "OSError File too large"], out.stderr[-2000:]
    assert list(tmp_path.iterdir()) == []


def test_check_output_file_accepts_new_parents_and_touches_nothing(tmp_path):
    assert _common.check_output_file(tmp_path / "a" / "b" / "c.json", "--json") == tmp_path / "a" / "b" / "c.json"
    assert list(tmp_path.iterdir()) == []  # checked (a probe file made and removed), nothing made
