"""Recoveries that say one line and no more: a launch ended by Ctrl-C or SIGTERM (exit 130 / 143,
saved, resumed to the same metrics) and a resume past a corrupt checkpoint (a warning, no
traceback), each run as ``python -m mjx_imitation`` with its stderr captured whole; the files'
check of a checkpoint (files.sha256) and a checkpoint written without one.

One tiny launch (1 run, M = 2, 3 updates of 1 walking step, a checkpoint after each) is the
reference, run in this process.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys

import pytest

from conftest import PROJECT_ROOT
from mjx_imitation import rundir, train
from mjx_imitation.errors import InputWarning

QUICK = PROJECT_ROOT / "configs" / "quick.yaml"
TINY = ["sweep.w_s=[0.0]", "sweep.runs_per_weight=1", "sweep.baseline=false", "learning.num_policies=2",
        "learning.num_updates=3", "trial.walking_steps=1", "checkpoint_every=1"]
PROGRAMS = train.Programs()


def launch(out, resume=False):
    return train.train(QUICK, out, overrides=TINY, resume=resume, programs=PROGRAMS)


def learned(run_dir) -> tuple:
    doc = json.loads((run_dir / "metrics.json").read_text())
    return doc["per_run"], doc["final"], doc["viapoints"]


# SIGINT and SIGTERM as a terminal leaves them, whatever this test process passes on (ignored or
# blocked in a test runner's worker), then the command itself.
AS_FROM_A_TERMINAL = ("import os, signal, sys; [signal.signal(s, signal.SIG_DFL) for s in (2, 15)]; "
                      "signal.pthread_sigmask(signal.SIG_UNBLOCK, {2, 15}); "
                      "os.execv(sys.executable, [sys.executable] + sys.argv[1:])")


def cli_train(out, *more) -> list[str]:
    return [sys.executable, "-c", AS_FROM_A_TERMINAL, "-m", "mjx_imitation", "train", str(QUICK), "--out",
            str(out), "--no-report", *[a for s in TINY for a in ("--set", s)], *more]


ENV = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("quiet") / "run"
    launch(out)
    return out


@pytest.mark.parametrize("signum, code, line", [(signal.SIGINT, 130, "interrupted"),
                                                (signal.SIGTERM, 143, "terminated (SIGTERM)")])
def test_a_launch_ended_by_a_signal_says_one_line_and_resumes_the_same(finished, tmp_path, signum, code, line):
    out = tmp_path / "run"
    proc = subprocess.Popen(cli_train(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV,
                            cwd=tmp_path)
    seen = []
    for text in proc.stdout:  # the signal right after the first learning update's line
        seen.append(text)
        if text.startswith("[learn   1/3]"):
            proc.send_signal(signum)
            break
    rest, err = proc.communicate(timeout=300)
    stdout = "".join(seen) + rest
    assert proc.returncode == code, (stdout, err)
    assert err == line + "\n", err  # the one line: no traceback, nothing else
    assert "interrupted at checkpoint" in stdout and "saved: resume with --resume" in stdout, stdout
    assert json.loads((out / "metrics.json").read_text())["completed_updates"] >= 1
    launch(out, resume=True)
    assert learned(out) == learned(finished)


def test_an_interrupt_between_a_checkpoint_and_its_metrics_writes_them_before_it_ends(finished, tmp_path,
                                                                                        monkeypatch):
    """Ctrl-C while metrics.json of a just-saved checkpoint is being written: the launch writes it
    again on its way out, so the saved run is complete, and a resume ends as the reference."""
    out = tmp_path / "run"
    real = rundir.RunDir.write_metrics
    calls = []

    def interrupted_once(self, doc):
        calls.append(doc["completed_updates"])
        if len(calls) == 1:
            raise KeyboardInterrupt
        real(self, doc)

    monkeypatch.setattr(rundir.RunDir, "write_metrics", interrupted_once)
    with pytest.raises(KeyboardInterrupt):
        launch(out)
    monkeypatch.undo()
    assert len(calls) == 2 and calls[0] == calls[1] >= 1, calls
    assert json.loads((out / "metrics.json").read_text())["completed_updates"] == calls[0]
    launch(out, resume=True)
    assert learned(out) == learned(finished)


def _delete_data(step_dir):
    for p in (step_dir / "default").rglob("*"):
        if p.is_file() and p.parent.name == "d":
            p.unlink()


CORRUPTIONS = {
    "data files deleted": _delete_data,  # orbax's concurrent reads fail one after another
    "manifest deleted": lambda d: (d / "default" / "manifest.ocdbt").unlink(),
}


@pytest.mark.parametrize("kind", list(CORRUPTIONS))
def test_resume_past_a_corrupt_checkpoint_prints_no_traceback(finished, tmp_path, kind):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    (out / "metrics.json").unlink()  # the resume redoes the final trial and writes it again
    CORRUPTIONS[kind](out / "checkpoints" / "3")
    proc = subprocess.run(cli_train(out, "--resume"), capture_output=True, text=True, env=ENV, cwd=tmp_path,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "Event loop is closed" not in proc.stderr, proc.stderr
    assert proc.stderr == "", proc.stderr
    assert "checkpoints/3: corrupt checkpoint skipped for checkpoint 2: " in proc.stdout, proc.stdout
    assert learned(out) == learned(finished)
    assert (out / "corrupt_checkpoints" / "3").is_dir()


def test_files_sha256_lists_every_file_orbax_wrote(finished):
    step = finished / "checkpoints" / "3"
    listed = dict(reversed(line.split("  ", 1)) for line in (step / rundir.FILES_DIGEST_FILE).read_text().splitlines())
    on_disk = sorted(p.relative_to(step).as_posix() for p in step.rglob("*")
                     if p.is_file() and p.name not in (rundir.FILES_DIGEST_FILE, rundir.DIGEST_FILE))
    assert sorted(listed) == on_disk and "default/manifest.ocdbt" in listed
    manifest = (step / "default" / "manifest.ocdbt").read_bytes()
    assert listed["default/manifest.ocdbt"] == hashlib.sha256(manifest).hexdigest()


@pytest.mark.parametrize("change, reason", [
    (lambda d: (d / "commit_success.txt").write_text("changed"), r"commit_success.txt changed \(its SHA-256 differs"),
    (lambda d: _delete_data(d), r"default/d/\S+ and \d+ more missing"),
    (lambda d: (d / rundir.FILES_DIGEST_FILE).write_text("not a listing\n"),
     r"files.sha256 cannot be read \(line 1 is not '<sha256>  <path>'\)"),
])
def test_a_checkpoint_whose_files_changed_is_skipped_before_orbax_reads_it(finished, tmp_path, change, reason):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    change(out / "checkpoints" / "3")
    with pytest.warns(InputWarning, match=r"checkpoints/3: corrupt checkpoint skipped for checkpoint 2: " + reason):
        assert rundir.restore(out).step == 2


@pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")  # orbax's closed-loop noise
@pytest.mark.parametrize("kind, reason", [
    ("manifest deleted", r"default/manifest\.ocdbt missing"),
    ("data files deleted", r"no data file in default/"),
])
def test_a_checkpoint_without_files_sha256_is_checked_for_orbaxs_files_before_orbax_reads_it(
        finished, tmp_path, kind, reason):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    for step in ("2", "3"):
        (out / "checkpoints" / step / rundir.FILES_DIGEST_FILE).unlink()
    assert rundir.restore(out).step == 3  # intact: restored as before files.sha256 existed
    CORRUPTIONS[kind](out / "checkpoints" / "3")
    with pytest.warns(InputWarning, match=r"checkpoints/3: corrupt checkpoint skipped for checkpoint 2: " + reason):
        assert rundir.restore(out).step == 2


def test_the_committed_runs_checkpoints_pass_the_check_of_orbaxs_files():
    """Their checkpoints were written before files.sha256 existed: orbax's files are all there."""
    from mjx_imitation.rundir import checkpoints

    steps = sorted((PROJECT_ROOT / "docs" / "bench").glob("**/checkpoints/[0-9]*"))
    assert steps
    for step_dir in steps:
        checkpoints._check_files(step_dir, int(step_dir.name))
