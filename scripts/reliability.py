"""The reliability cases, run against the command line in subprocesses.

    .venv/bin/python scripts/reliability.py [--work DIR] [--groups G,G,...] [--quick]

runs every group (about 15 minutes on 2 CPU cores); ``--groups clobber,numbers,sizes,parsers,small``
(``FAST_GROUPS``, about a minute) is what ``make test`` runs, through
tests/test_reliability_script.py. Every case runs ``python -m mjx_imitation ...`` and is *clean* when
the command does what it promises: a one-line ``error: ...`` with exit code 2 and no traceback for
bad input, nothing overwritten or partial left behind, and for a killed training run a
``--resume`` that ends with the same metrics.json numbers (per_run, final, viapoints) as an
uninterrupted run; every other case is a *defect*. Groups:

- clobber: an output that is one of the command's inputs (segment --json, play --json, view
  --save, export --out, render --out, train --rerun save), refused with the input untouched;
- numbers: play's numbers that are not numbers or far too big (--seconds inf / 1e12, --steps
  10^9, --control-hz 0 / nan, --gain-scale nan, --friction-scale inf), a looping motion of period
  1e7 s and one whose last via-point is at 1e7 s;
- sizes: a launch with 10^9 updates, and one with M = 10^6 (refused before any work, in bounded
  memory);
- parsers: deeply nested YAML and JSON motion files, 5,000-digit integers in a motion file and a
  config;
- small: argparse's refusals in the one-line form (segment --format kinect3, play --steps ten)
  and YAML merge keys accepted;
- recordings: a native CSV with a clock gap (refused; with --gaps split, segmented in pieces), one
  spanning 28 h, an NPZ declaring a 358 GiB array, an NPZ that would decompress 1,000-fold, and a
  10^6-frame recording segmented within 2 GB;
- tracebacks: Ctrl-C in a command's first second, Ctrl-C during learning and a resume past a
  corrupt checkpoint, each with its stderr compared whole;
- inputs: bad configs, /dev/zero, an oversized motion file, a lock held by a second launch;
- paths: every bad output path (under a file, a directory, /dev/full, an unwritable directory,
  a wrong suffix) of play --json, train --out, view --save, export --out;
- corrupt: the latest checkpoint's files deleted, zeroed, bit-flipped, cut short or replaced by
  another step's valid ones (7 kinds), then ``train --resume``, ``export`` and ``view`` (each must
  skip it with a one-line warning and print no traceback);
- kill: a tiny launch (1 run, M = 2, 4 updates, a checkpoint after each) killed by SIGKILL at 7
  moments (the demonstration, the compile, after updates 1-3, the final trial, the report), and
  by SIGTERM and SIGINT at 5 (the compile, after updates 1 and 3, inside two checkpoint saves;
  they must save and exit 143 / 130 without a traceback), then resumed.

It prints one line per case (clean or DEFECT, seconds, the command's peak RSS), then "cases tried
N, clean K, defects D" and the same per group. Compiles go through a persistent XLA cache in the
work directory, so the launches compile the tiny program once. The tests in
tests/test_reliability.py and tests/test_cli_bounds.py cover the same ground in process.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TINY = ["sweep.w_s=[0.0]", "sweep.runs_per_weight=1", "sweep.baseline=false", "learning.num_policies=2",
        "learning.num_updates=4", "trial.walking_steps=1", "checkpoint_every=1"]
FAST_GROUPS = ("clobber", "numbers", "sizes", "parsers", "small")
SLOW_GROUPS = ("recordings", "tracebacks", "inputs", "paths", "corrupt", "kill")


@dataclasses.dataclass
class Result:
    group: str
    case: str
    clean: bool
    note: str
    seconds: float
    peak_rss_mb: float


RESULTS: list[Result] = []


@dataclasses.dataclass
class Ran:
    """A finished command: its exit code, output, wall seconds and peak resident memory (MB)."""

    returncode: int
    stdout: str
    stderr: str
    seconds: float
    peak_rss_mb: float


def env(work: Path) -> dict:
    return {**os.environ, "JAX_PLATFORMS": "cpu", "JAX_COMPILATION_CACHE_DIR": str(work / "xla_cache"),
            "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0", "PYTHONUNBUFFERED": "1"}


def cli(*args) -> list[str]:
    return [sys.executable, "-m", "mjx_imitation", *map(str, args)]


# Every command runs under this small launcher: it starts the command with SIGINT and SIGTERM as a
# terminal leaves them (this script may run in the background, with them ignored), passes both
# on to it, writes the command's own peak RSS (os.wait4; KB) to the file argv[1] and ends as the
# command did. A child's ru_maxrss counts the memory of the process it was started from, so the
# command is started from this launcher, never from this script (which holds the test data).
LAUNCHER = """
import os, signal, subprocess, sys
for s in (signal.SIGINT, signal.SIGTERM):
    signal.signal(s, signal.SIG_DFL)
signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
p = subprocess.Popen(sys.argv[2:])
for s in (signal.SIGINT, signal.SIGTERM):
    signal.signal(s, lambda n, f: p.send_signal(n))
_, status, usage = os.wait4(p.pid, 0)
with open(sys.argv[1], "w") as f:
    f.write(str(usage.ru_maxrss))
code = os.waitstatus_to_exitcode(status)
if code < 0:
    signal.signal(-code, signal.SIG_DFL)
    os.kill(os.getpid(), -code)
sys.exit(code)
"""


def start(argv, work, **popen) -> tuple[subprocess.Popen, Path]:
    """Start ``argv`` under LAUNCHER, in a process group of its own; (the launcher, its RSS file)."""
    fd, rss_file = tempfile.mkstemp(prefix="rss-", dir=work)
    os.close(fd)
    proc = subprocess.Popen([sys.executable, "-c", LAUNCHER, rss_file, *map(str, argv)], env=env(work),
                            start_new_session=True, **popen)
    return proc, Path(rss_file)


def send(proc: subprocess.Popen, sig) -> None:
    """A signal to the command: SIGKILL to its whole process group, anything else through the launcher."""
    if proc.poll() is None:
        os.killpg(proc.pid, sig) if sig == signal.SIGKILL else proc.send_signal(sig)


def train_args(out, *more) -> list[str]:
    sets = [x for s in TINY for x in ("--set", s)]
    return cli("train", "quick", "--out", out, *sets, *more)


def waited(proc: subprocess.Popen, rss_file: Path, timeout: float, t0: float) -> tuple[int, float, float]:
    """Wait for a started command (its process group killed after ``timeout`` s): its exit code,
    seconds since ``t0`` and peak RSS in MB (0 where the launcher could not say)."""
    timer = threading.Timer(timeout, send, (proc, signal.SIGKILL))
    timer.start()
    try:
        code = proc.wait()
    finally:
        timer.cancel()
    try:
        rss = int(rss_file.read_text()) / 1024.0
    except (OSError, ValueError):
        rss = 0.0
    rss_file.unlink(missing_ok=True)
    return code, time.perf_counter() - t0, rss


def run(argv, work, timeout=900, cwd=ROOT) -> Ran:
    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc, rss_file = start(argv, work, stdout=out, stderr=err, text=True, cwd=cwd)
        code, seconds, rss = waited(proc, rss_file, timeout, t0)
        out.seek(0)
        err.seek(0)
        return Ran(code, out.read(), err.read(), seconds, rss)


def record(group, case, clean, note="", ran=()):
    """One case's result; ``ran``: the commands it ran (a Ran or several), timed and measured."""
    ran = [ran] if isinstance(ran, Ran) else list(ran)
    seconds = sum(r.seconds for r in ran)
    rss = max((r.peak_rss_mb for r in ran), default=0.0)
    RESULTS.append(Result(group, case, bool(clean), note, seconds, rss))
    print(f"[{'clean' if clean else 'DEFECT'}] {group}: {case} ({seconds:.1f} s, {rss:.0f} MB)"
          + (f": {note}" if note else ""), flush=True)


def quiet(proc) -> bool:
    """No traceback on stderr, and none of orbax's closed-loop noise."""
    return "Traceback" not in proc.stderr and "Event loop is closed" not in proc.stderr


def one_line_error(proc) -> tuple[bool, str]:
    """Exit 2, exactly one stderr line starting 'error: ' (warnings allowed before), no traceback."""
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("error: ")]
    ok = proc.returncode == 2 and len(errors) == 1 and "Traceback" not in proc.stderr
    return ok, (errors[0] if errors else f"rc {proc.returncode}: {proc.stderr.strip()[-300:]}")


def learned(run_dir: Path):
    doc = json.loads((run_dir / "metrics.json").read_text())
    return doc["per_run"], doc["final"], doc["viapoints"]


# ------------------------------------------------------------------------------------------------
# kill at several moments, then resume


def launch_and_signal(argv, work: Path, pattern: str, delay: float, sig) -> Ran:
    """Start ``argv``, send ``sig`` ``delay`` s after a stdout line matches ``pattern`` (its
    stdout then holds the lines seen)."""
    t0 = time.perf_counter()
    proc, rss_file = start(argv, work, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    seen = []
    fired = threading.Event()

    def fire():
        time.sleep(delay)
        send(proc, sig)
        fired.set()

    for line in proc.stdout:
        seen.append(line)
        if not fired.is_set() and re.search(pattern, line) and not any(t.name == "killer" for t in threading.enumerate()):
            threading.Thread(target=fire, name="killer", daemon=True).start()
    err = proc.stderr.read()
    code, seconds, rss = waited(proc, rss_file, 900, t0)
    return Ran(code, "".join(seen), err, seconds, rss)


MOMENTS = [  # (name, stdout pattern, delay s)
    ("during the demonstration", r"^demonstration: the procedural", 0.0),
    ("while compiling", r"^training: ", 1.0),
    ("after update 1", r"\[learn +1/4\]", 0.0),
    ("after update 2", r"\[learn +2/4\]", 0.05),
    ("after update 3", r"\[learn +3/4\]", 0.2),
    ("in the final trial", r"\[learn +4/4\]", 0.0),
    ("in the report", r"^\[final\]", 0.3),
]


def kills(work: Path, reference: Path, quick: bool):
    plan = [(name, pat, d, signal.SIGKILL) for name, pat, d in MOMENTS]
    soft = [m for m in MOMENTS if m[0] in ("while compiling", "after update 1", "after update 3")]
    soft += [("in the checkpoint save after update 2", r"\[learn +2/4\]", 0.02),
             ("in the checkpoint save after update 3", r"\[learn +3/4\]", 0.1)]
    plan += [(name, pat, d, s) for s in (signal.SIGTERM, signal.SIGINT) for name, pat, d in soft]
    if quick:
        plan = plan[2:3] + plan[-1:]
    want = learned(reference)
    for k, (name, pattern, delay, sig) in enumerate(plan):
        out = work / f"kill{k}"
        killed = launch_and_signal(train_args(out), work, pattern, delay, sig)
        rc, text = killed.returncode, killed.stdout + killed.stderr
        signame = signal.Signals(sig).name
        notes = [f"rc {rc}"]
        clean = True
        if sig != signal.SIGKILL and rc not in (0, 130, 143):
            clean, notes = False, notes + ["no clean exit"]
        if sig == signal.SIGTERM and rc == 143 and "saved" not in text:
            clean, notes = False, notes + ["no save message"]
        if sig != signal.SIGKILL and "Traceback" in text:
            clean, notes = False, notes + ["traceback"]
        resumed = run(train_args(out, "--resume", "--no-report"), work)
        if resumed.returncode != 0:
            clean, notes = False, notes + [f"resume rc {resumed.returncode}: {resumed.stderr.strip()[-200:]}"]
        elif learned(out) != want:
            clean, notes = False, notes + ["resumed metrics differ"]
        else:
            notes.append("resumed identical")
        record("kill", f"{signame} {name}", clean, ", ".join(notes), [killed, resumed])
        shutil.rmtree(out, ignore_errors=True)


# ------------------------------------------------------------------------------------------------
# corrupt checkpoints


def _data_files(step_dir: Path, index: bool):
    return [p for p in (step_dir / "default").rglob("*")
            if p.is_file() and p.parent.name == "d" and (("ocdbt.process_0" in str(p)) != index)]


def _flip(p: Path):
    b = bytearray(p.read_bytes())
    for i in range(len(b) // 3, len(b), 7):
        b[i] ^= 0xFF
    p.write_bytes(bytes(b))


def _swap_in_previous(d: Path):
    shutil.rmtree(d / "default")
    shutil.copytree(d.parent / str(int(d.name) - 1) / "default", d / "default")


CORRUPTIONS = {
    "manifest deleted": lambda d: (d / "default" / "manifest.ocdbt").unlink(),
    "data zeroed": lambda d: [p.write_bytes(bytes(p.stat().st_size)) for p in _data_files(d, False)],
    "data bytes flipped": lambda d: [_flip(p) for p in _data_files(d, False)],
    "index bytes flipped": lambda d: [_flip(p) for p in _data_files(d, True)],
    "data cut short": lambda d: [p.write_bytes(p.read_bytes()[:10]) for p in _data_files(d, False)],
    "data files deleted": lambda d: [p.unlink() for p in _data_files(d, False)],
    "other valid data": _swap_in_previous,
}


def corrupt(work: Path, reference: Path, quick: bool):
    want = learned(reference)
    kinds = list(CORRUPTIONS)[:2] if quick else list(CORRUPTIONS)
    for kind in kinds:
        for command in ("train --resume", "export", "view"):
            out = work / "corrupt"
            shutil.rmtree(out, ignore_errors=True)
            shutil.copytree(reference, out)
            CORRUPTIONS[kind](out / "checkpoints" / "4")
            if command == "train --resume":
                proc = run(train_args(out, "--resume", "--no-report"), work)
                ok = proc.returncode == 0 and learned(out) == want and re.search(
                    r"checkpoints/4: corrupt checkpoint skipped for checkpoint 3", proc.stdout) and quiet(proc)
                note = "resumed from 3, identical" if ok else f"rc {proc.returncode}: {proc.stderr.strip()[-200:]}"
            elif command == "export":
                proc = run(cli("export", out, "--out", work / "walk.json"), work)
                warned = [ln for ln in proc.stderr.splitlines() if ln.startswith("warning: ")]
                ok = proc.returncode == 0 and len(warned) == 1 and "checkpoints/4" in warned[0] \
                    and "checkpoint step 3" in proc.stdout and not list(work.glob("walk.json.tmp")) and quiet(proc)
                note = warned[0][:140] if ok else f"rc {proc.returncode}: {proc.stderr.strip()[-200:]}"
            else:
                proc = run(cli("view", out, "--save", work / "v.rrd", "--seconds", "0.2", "--quiet"), work)
                warned = [ln for ln in proc.stderr.splitlines() if ln.startswith("warning: ")]
                ok = proc.returncode == 0 and len(warned) == 1 and "checkpoints/4" in warned[0] \
                    and (work / "v.rrd").is_file() and not list(work.glob(".v.*")) and quiet(proc)
                note = "warned, .rrd written" if ok else f"rc {proc.returncode}: {proc.stderr.strip()[-200:]}"
            record("corrupt", f"{kind}: {command}", ok, note, proc)
    npz = work / "corrupt"
    shutil.rmtree(npz, ignore_errors=True)
    shutil.copytree(reference, npz)
    (npz / "demonstration.npz").write_bytes((npz / "demonstration.npz").read_bytes()[:200])
    proc = run(train_args(npz, "--resume", "--no-report"), work)
    record("corrupt", "demonstration.npz cut short: train --resume", proc.returncode == 0 and
           "rebuilding it from the recording" in proc.stdout and learned(npz) == want, f"rc {proc.returncode}", proc)


# ------------------------------------------------------------------------------------------------
# bad output paths and bad inputs


def paths(work: Path, reference: Path):
    (work / "file").write_text("x")
    for suffix in (".json", ".rrd", ""):
        (work / f"dir{suffix}").mkdir(exist_ok=True)
    recording = reference / "demonstration.csv"
    commands = {
        "play --json": (lambda p: cli("play", "stand", "--seconds", "0.1", "--json", p), "o.json", None),
        "export --out": (lambda p: cli("export", reference, "--out", p), "o.json", ".json"),
        "view --save": (lambda p: cli("view", recording, "--no-segmentation", "--save", p), "o.rrd", ".rrd"),
        "train --out": (lambda p: train_args(p), "run", None),
    }
    for command, (argv, name, suffix) in commands.items():
        cases = {"under a file": work / "file" / name, "a directory": work / f"dir{suffix or '.json'}",
                 "/dev/full": "/dev/full", "an unwritable directory": f"/proc/{name}"}
        if command == "train --out":
            cases["a directory"] = work / "file"  # for train, a file where its directory should be
        if suffix:  # the commands whose output format is fixed by the name (play --json writes any name)
            cases["a wrong suffix"] = work / "o.png"
        for case, path in cases.items():
            proc = run(argv(path), work)
            ok, line = one_line_error(proc)
            leftovers = [p.name for p in work.iterdir() if p.name.startswith((".o.", "o.")) or p.suffix == ".tmp"]
            record("paths", f"{command}: {case}", ok and not leftovers, line[:120], proc)


def inputs(work: Path, reference: Path):
    bad = {
        "config is a directory": work,
        "config is binary": work / "bin.yaml",
        "config is empty": work / "empty.yaml",
        "config has a duplicate key": work / "dup.yaml",
        "config is /dev/zero": "/dev/zero",
    }
    (work / "bin.yaml").write_bytes(b"seed: \xff\xfe\n")
    (work / "empty.yaml").write_text("# nothing\n")
    (work / "dup.yaml").write_text("seed: 1\nseed: 2\n")
    for case, path in bad.items():
        proc = run(cli("train", path, "--out", work / "never"), work)
        ok, line = one_line_error(proc)
        record("inputs", case, ok and not (work / "never").exists(), line[:120], proc)
    for case, setting in [("epsilon_deg = inf", "learning.epsilon_deg=.inf"),
                          ("a joint listed twice", "learning.joints=[left_knee_pitch,left_knee_pitch]"),
                          ("a huge seed", "seed=99999999999999999999")]:
        proc = run(train_args(work / "never", "--set", setting), work)
        ok, line = one_line_error(proc)
        record("inputs", case, ok and not (work / "never").exists() and proc.seconds < 120, line[:120], proc)
    proc = run(cli("segment", "/dev/zero", "--format", "native"), work)
    ok, line = one_line_error(proc)
    record("inputs", "segment /dev/zero --format native", ok and proc.seconds < 60, line[:120], proc)
    big = work / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(100 << 20)
    proc = run(cli("play", big, "--seconds", "0.1"), work)
    ok, line = one_line_error(proc)
    record("inputs", "a 100 MB motion file", ok, line[:120], proc)
    # a second launch while one holds the directory's lock
    out = work / "locked"
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(reference, out)
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from mjx_imitation import rundir; "
                               "l = rundir.RunDir(sys.argv[1]).lock().acquire(); print('held', flush=True); "
                               "time.sleep(600)", str(out)], stdout=subprocess.PIPE, text=True, env=env(work))
    holder.stdout.readline()
    proc = run(train_args(out, "--resume"), work)
    holder.kill()
    holder.wait()
    ok, line = one_line_error(proc)
    record("inputs", "a second --resume on a locked directory", ok and f"pid {holder.pid}" in line
           and proc.seconds < 60, line[:120], proc)


# ------------------------------------------------------------------------------------------------
# the fast groups: no launch, each command refused (or done) in seconds


def refused(group, case, proc, *, kept=(), before=None, contains="", work=None, listing=None):
    """Record a case that must end in one ``error:`` line: ``kept`` files unchanged (bytes as in
    ``before``), ``contains`` in the line, nothing new in ``work`` (``listing``: its names before)."""
    ok, line = one_line_error(proc)
    ok = ok and contains in line and all(Path(k).read_bytes() == b for k, b in zip(kept, before or ()))
    if work is not None and listing is not None:
        ok = ok and sorted(x.name for x in work.iterdir()) == listing
    record(group, case, ok, line[:140], proc)


def demo_recording(path: Path, seconds: float = 4.0) -> Path:
    from mjx_imitation import demonstrator as dm

    dm.write(path, dm.demonstrate([dm.Segment("stand", seconds)], seed=1))
    return path


def motion_text(last: float = 1.0, period: float | None = None) -> str:
    loop = f"loop: true\nperiod: {period}\n" if period is not None else ""
    return f"joints: [head_yaw]\n{loop}viapoints:\n  - {{time: 0, angles: [0]}}\n  - {{time: {last}, angles: [5]}}\n"


def clobber(work: Path, reference=None):
    d = work / "clobber"
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir()
    rec = demo_recording(d / "self.csv").rename(d / "self.txt")  # a recording under a name of any kind
    motion = d / "m.yaml"
    motion.write_text(motion_text())
    rrd, mp4 = d / "old.rrd", d / "clip.mp4"
    rrd.write_text("recording\n")
    mp4.write_text("recording\n")
    run_dir = d / "run"
    (run_dir / "checkpoints" / "4").mkdir(parents=True)
    (run_dir / "config.yaml").write_text("seed: 0\n")
    (run_dir / "metrics.json").write_text("{}\n")
    cfg = d / "train.rrd"
    cfg.write_text((ROOT / "configs" / "quick.yaml").read_text())
    cases = {
        "segment self.txt --json self.txt": (cli("segment", rec, "--json", rec), rec),
        "play m.yaml --json m.yaml": (cli("play", motion, "--json", motion), motion),
        "view old.rrd --save old.rrd": (cli("view", rrd, "--save", rrd), rrd),
        "export RUN --out RUN/metrics.json": (cli("export", run_dir, "--out", run_dir / "metrics.json"),
                                              run_dir / "metrics.json"),
        "render clip.mp4 --out clip.mp4": (cli("render", mp4, "--out", mp4, "--no-png"), mp4),
        "train CFG --rerun save:CFG": (cli("train", cfg, "--out", d / "new-run", "--rerun", f"save:{cfg}"), cfg),
    }
    for case, (argv, kept) in cases.items():
        before, listing = kept.read_bytes(), sorted(x.name for x in d.iterdir())
        refused("clobber", case, run(argv, work), kept=[kept], before=[before],
                contains="an output never overwrites an input", work=d, listing=listing)


def numbers(work: Path, reference=None):
    d = work / "numbers"
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir()
    for option, value in [("--seconds", "inf"), ("--seconds", "1e12"), ("--steps", "1000000000"),
                          ("--control-hz", "0"), ("--control-hz", "nan"), ("--gain-scale", "nan"),
                          ("--friction-scale", "inf")]:
        refused("numbers", f"play walk {option} {value}", run(cli("play", "walk", option, value), work),
                contains=option)
    for name, text in [("a looping motion of period 1e7 s", motion_text(period=1e7)),
                       ("a motion whose last via-point is at 1e7 s", motion_text(last=1e7))]:
        f = d / f"{name.split()[1]}.yaml"
        f.write_text(text)
        refused("numbers", f"play {name}", run(cli("play", f), work), contains="3600 s")


def sizes(work: Path, reference=None):
    for case, setting in [("10^9 updates", "learning.num_updates=1000000000"),
                          ("M = 10^6", "learning.num_policies=1000000")]:
        out = work / "never"
        shutil.rmtree(out, ignore_errors=True)
        proc = run(train_args(out, "--set", setting), work)
        ok, line = one_line_error(proc)
        record("sizes", f"train {case}", ok and not out.exists() and proc.seconds < 120 and proc.peak_rss_mb < 2048,
               line[:140], proc)


def parsers(work: Path, reference=None):
    d = work / "parsers"
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir()
    files = {
        "deep.yaml": "joints: " + "[" * 5000 + "]" * 5000 + "\n",
        "deep.json": '{"joints": ' + "[" * 100_000 + "]" * 100_000 + "}",
        "huge.yaml": "joints: [head_yaw]\nviapoints:\n  - {time: 0, angles: [" + "7" * 5000 + "]}\n",
        "huge.json": '{"joints": ["head_yaw"], "viapoints": [{"time": 0, "angles": [' + "7" * 5000 + "]}]}",
    }
    for name, text in files.items():
        (d / name).write_text(text)
        what = "nested too deeply" if name.startswith("deep") else "5000 digits"
        refused("parsers", f"play {name} ({what})", run(cli("play", d / name), work), contains=what)
    seed = d / "seed.yaml"
    seed.write_text("seed: " + "1" * 5000 + "\n")
    refused("parsers", "train a config with a 5000-digit seed", run(cli("train", seed, "--out", d / "run"), work),
            contains="5000 digits")


def small(work: Path, reference=None):
    d = work / "small"
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir()
    rec = demo_recording(d / "demo.csv", 2.0)
    for case, argv, start in [("segment --format kinect3", cli("segment", rec, "--format", "kinect3"),
                               "error: argument --format: invalid choice: 'kinect3'"),
                              ("play --steps ten", cli("play", "walk", "--steps", "ten"),
                               "error: argument --steps: invalid int value: 'ten'")]:
        proc = run(argv, work)
        ok, line = one_line_error(proc)
        record("small", case, ok and line.startswith(start) and "usage:" not in proc.stderr, line[:140], proc)
    merged = d / "merge.yaml"
    merged.write_text("joints: [head_yaw]\nviapoints:\n  - &v {time: 0, angles: [0]}\n  - {<<: *v, time: 0.5}\n")
    proc = run(cli("play", merged, "--engine", "mujoco"), work)
    ok = proc.returncode == 0 and json.loads(proc.stdout)["sim_seconds"] > 0 and quiet(proc)
    record("small", "a motion file with a YAML merge key (<<) plays", ok, f"rc {proc.returncode}", proc)


# ------------------------------------------------------------------------------------------------
# recordings: bounded before allocation, long ones in bounded memory


def _native_csv(path: Path, time_s) -> Path:
    from mjx_imitation.mocap import write_native

    rng = np.random.default_rng(0)
    joints = np.tile(rng.normal(0.0, 0.3, (1, 16, 3)) + [0.0, 0.0, 1.0], (len(time_s), 1, 1))
    return write_native(path, np.asarray(time_s, float), joints)


def _npz_of_zeros(path: Path, frames: int, data: bool) -> Path:
    """An NPZ of time [frames] and joints [frames, 16, 3] float64: the .npy headers alone (data
    False), or every byte, zeros, deflated (a 1,000-fold decompression)."""
    import zipfile

    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, shape in (("time", (frames,)), ("joints", (frames, 16, 3))):
            with zf.open(name + ".npy", "w", force_zip64=True) as f:
                np.lib.format.write_array_header_2_0(f, {"descr": "<f8", "fortran_order": False, "shape": shape})
                left = int(np.prod(shape)) * 8 if data else 0
                block = bytes(1 << 24)
                while left > 0:
                    f.write(block[:min(left, len(block))])
                    left -= len(block)
    return path


def _long_recording(path: Path, frames: int) -> Path:
    """A person walking and standing for ``frames`` frames at 30 Hz (a 40 s demonstrator take
    repeated), as a native NPZ."""
    from mjx_imitation import demonstrator as dm
    from mjx_imitation.mocap import write_native

    take = dm.demonstrate([dm.Segment("walk", 20.0), dm.Segment("stand", 20.0)], seed=3)
    keep = np.any(take.joints != 0, axis=(1, 2))  # dropped frames are zeros: keep tracked ones
    joints = np.resize(take.joints[keep], (frames, 16, 3))
    return write_native(path, np.arange(frames) / 30.0, joints)


def recordings(work: Path, reference=None):
    d = work / "recordings"
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir()
    gap = _native_csv(d / "gap.csv", np.concatenate([np.arange(0, 10, 1 / 30), 200 + np.arange(0, 10, 1 / 30)]))
    refused("recordings", "a clock gap of 190 s: refused", run(cli("segment", gap), work), contains="gap")
    proc = run(cli("segment", gap, "--gaps", "split"), work)
    ok = proc.returncode == 0 and len(json.loads(proc.stdout).get("pieces", [])) == 2 and quiet(proc)
    record("recordings", "a clock gap of 190 s: --gaps split segments 2 pieces", ok, f"rc {proc.returncode}", proc)
    span = _native_csv(d / "span.csv", np.arange(0, 100_000, 30.0))
    refused("recordings", "a recording spanning 28 h", run(cli("segment", span), work), contains="max_span_s")
    refused("recordings", "an NPZ declaring a 358 GiB array",
            run(cli("segment", _npz_of_zeros(d / "huge.npz", 1_000_000_000, data=False)), work),
            contains="1000000000 frames")
    refused("recordings", "an NPZ that decompresses 1,000-fold",
            run(cli("segment", _npz_of_zeros(d / "bomb.npz", 1_000_000, data=True)), work),
            contains="npz_max_ratio")
    frames = 1_000_000
    long = _long_recording(d / "long.npz", frames)
    proc = run(cli("segment", long, "--quiet", "--json", d / "long.json"), work, timeout=3600)
    ok = proc.returncode == 0 and proc.peak_rss_mb <= 2048 and quiet(proc) and (d / "long.json").is_file()
    speed = frames / 30.0 / max(proc.seconds, 1e-9)
    record("recordings", "a 10^6-frame recording (9.3 h) segments within 2 GB", ok,
           f"rc {proc.returncode}, {speed:.0f}x real time", proc)
    shutil.rmtree(d, ignore_errors=True)


# ------------------------------------------------------------------------------------------------
# tracebacks: the recoveries say one line and no more


def tracebacks(work: Path, reference: Path):
    d = work / "tracebacks"
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir()
    rec = demo_recording(d / "demo.csv", 3.0)
    for delay in (0.3, 0.7, 1.2):
        out = d / "out.json"
        t0 = time.perf_counter()
        proc, rss_file = start(cli("segment", rec, "--json", out), work, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, cwd=ROOT)
        time.sleep(delay)
        send(proc, signal.SIGINT)
        _, err = proc.communicate(timeout=300)
        code, seconds, rss = waited(proc, rss_file, 60, t0)
        ran = Ran(code, "", err, seconds, rss)
        record("tracebacks", f"Ctrl-C {delay} s into segment", code == 130 and err == "interrupted\n"
               and not out.exists(), f"rc {code}, stderr {err.strip()[-120:]!r}", ran)
    out = d / "run"
    killed = launch_and_signal(train_args(out), work, r"\[learn +1/4\]", 0.0, signal.SIGINT)
    resumed = run(train_args(out, "--resume", "--no-report"), work)
    ok = (killed.returncode == 130 and killed.stderr == "interrupted\n" and resumed.returncode == 0
          and learned(out) == learned(reference))
    record("tracebacks", "Ctrl-C during learning: one line, exit 130, resumed identical", ok,
           f"rc {killed.returncode}, stderr {killed.stderr.strip()[-120:]!r}", [killed, resumed])
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(reference, out)
    for p in (out / "checkpoints" / "4" / "default").rglob("*"):
        if p.is_file() and p.parent.name == "d":
            p.unlink()
    proc = run(train_args(out, "--resume", "--no-report"), work)
    ok = proc.returncode == 0 and proc.stderr == "" and learned(out) == learned(reference)
    record("tracebacks", "resume past a corrupt latest checkpoint: nothing on stderr", ok,
           f"rc {proc.returncode}, stderr {proc.stderr.strip()[-120:]!r}", proc)
    shutil.rmtree(d, ignore_errors=True)


GROUPS = {"clobber": clobber, "numbers": numbers, "sizes": sizes, "parsers": parsers, "small": small,
          "recordings": recordings, "tracebacks": tracebacks, "inputs": None, "paths": None, "corrupt": None,
          "kill": None}


def summary(seconds: float) -> str:
    """The counts: in all, then per group (cases, clean, defects, seconds, the largest peak RSS)."""
    clean = sum(r.clean for r in RESULTS)
    lines = [f"cases tried {len(RESULTS)}, clean {clean}, defects {len(RESULTS) - clean} ({seconds:.0f} s)",
             "| group | cases | clean | defects | seconds | largest peak RSS (MB) |", "|---|---:|---:|---:|---:|---:|"]
    for group in dict.fromkeys(r.group for r in RESULTS):
        rows = [r for r in RESULTS if r.group == group]
        good = sum(r.clean for r in rows)
        lines.append(f"| {group} | {len(rows)} | {good} | {len(rows) - good} | {sum(r.seconds for r in rows):.0f} "
                     f"| {max(r.peak_rss_mb for r in rows):.0f} |")
    lines += [f"  defect: {r.group}: {r.case} ({r.note})" for r in RESULTS if not r.clean]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--work", help="work directory (default: a temporary one, removed at the end)")
    p.add_argument("--quick", action="store_true", help="a few cases of the corrupt and kill groups (a smoke test)")
    p.add_argument("--groups", default=",".join(FAST_GROUPS + SLOW_GROUPS),
                   help=f"comma-separated, of {', '.join(GROUPS)} (default: all)")
    args = p.parse_args(argv)
    groups = args.groups.split(",")
    unknown = [g for g in groups if g not in GROUPS]
    if unknown:
        p.error(f"unknown group(s) {', '.join(unknown)}")
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="mjx-reliability-"))
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    reference = work / "reference"
    if set(groups) - set(FAST_GROUPS) and not (reference / "metrics.json").exists():
        shutil.rmtree(reference, ignore_errors=True)
        proc = run(train_args(reference), work)
        if proc.returncode != 0:
            print(proc.stdout[-2000:], proc.stderr[-2000:])
            return 1
    for group in groups:
        if GROUPS[group] is not None:
            GROUPS[group](work, reference)
        elif group in ("inputs", "paths"):
            {"inputs": inputs, "paths": paths}[group](work, reference)
        elif group == "corrupt":
            corrupt(work, reference, args.quick)
        else:
            kills(work, reference, args.quick)
    print("\n" + summary(time.perf_counter() - t0))
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if all(r.clean for r in RESULTS) else 1


if __name__ == "__main__":
    sys.exit(main())
