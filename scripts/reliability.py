"""The slow reliability cases, run against the command line in subprocesses.

    .venv/bin/python scripts/reliability.py [--work DIR] [--quick]

Every case runs ``python -m mjx_imitation ...`` and is *clean* when the command does what the
issue promises: a one-line ``error: ...`` with exit code 2 and no traceback for bad input, nothing
partial left behind, and for a killed training run a ``--resume`` that ends with the same
metrics.json numbers (per_run, final, viapoints) as an uninterrupted run. Groups:

- kill: a tiny launch (1 run, M = 2, 4 updates, a checkpoint after each) killed by SIGKILL at 7
  moments (the demonstration, the compile, after updates 1-3, the final trial, the report), and
  by SIGTERM and SIGINT at 5 (the compile, after updates 1 and 3, inside two checkpoint saves;
  they must save and exit 143 / 130 without a traceback), then resumed;
- corrupt: the latest checkpoint's files deleted, zeroed, bit-flipped, cut short or replaced by
  another step's valid ones (7 kinds), then
  ``train --resume``, ``export`` and ``view`` (each must skip it with a one-line warning);
- paths: every bad output path (under a file, a directory, /dev/full, an unwritable directory,
  a wrong suffix) of play --json, train --out, view --save, export --out;
- inputs: bad configs, a launch too big for memory, /dev/zero, an oversized motion file, a lock
  held by a second launch.

The tests in tests/test_reliability.py cover the same ground fast, in process; this script is
the end-to-end check. It prints one line per case, then "cases tried N, cases clean K" and a
summary per group. Compiles go through a persistent XLA cache in the work directory, so the ~30
launches compile the tiny program once.
"""

from __future__ import annotations

import argparse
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

ROOT = Path(__file__).resolve().parents[1]
TINY = ["sweep.w_s=[0.0]", "sweep.runs_per_weight=1", "sweep.baseline=false", "learning.num_policies=2",
        "learning.num_updates=4", "trial.walking_steps=1", "checkpoint_every=1"]
RESULTS: list[tuple[str, str, bool, str]] = []  # (group, case, clean, note)


def env(work: Path) -> dict:
    return {**os.environ, "JAX_PLATFORMS": "cpu", "JAX_COMPILATION_CACHE_DIR": str(work / "xla_cache"),
            "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0", "PYTHONUNBUFFERED": "1"}


def cli(*args) -> list[str]:
    return [sys.executable, "-m", "mjx_imitation", *map(str, args)]


def train_args(out, *more) -> list[str]:
    sets = [x for s in TINY for x in ("--set", s)]
    return cli("train", "quick", "--out", out, *sets, *more)


def run(argv, work, timeout=900) -> subprocess.CompletedProcess:
    return subprocess.run(argv, capture_output=True, text=True, timeout=timeout, env=env(work), cwd=ROOT)


def record(group, case, clean, note=""):
    RESULTS.append((group, case, bool(clean), note))
    print(f"[{'clean' if clean else 'NOT CLEAN'}] {group}: {case}" + (f" ({note})" if note else ""), flush=True)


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


def launch_and_kill(out: Path, work: Path, pattern: str, delay: float, sig) -> tuple[int, str]:
    """Start a tiny launch, send ``sig`` ``delay`` s after a stdout line matches ``pattern``."""
    proc = subprocess.Popen(train_args(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env(work), cwd=ROOT)
    seen = []
    fired = threading.Event()

    def fire():
        time.sleep(delay)
        if proc.poll() is None:
            proc.send_signal(sig)
        fired.set()

    for line in proc.stdout:
        seen.append(line)
        if not fired.is_set() and re.search(pattern, line) and not any(t.name == "killer" for t in threading.enumerate()):
            threading.Thread(target=fire, name="killer", daemon=True).start()
    proc.wait(timeout=900)
    err = proc.stderr.read()
    return proc.returncode, "".join(seen) + err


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
        rc, text = launch_and_kill(out, work, pattern, delay, sig)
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
        record("kill", f"{signame} {name}", clean, ", ".join(notes))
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
                    r"checkpoints/4: corrupt checkpoint skipped for checkpoint 3", proc.stdout)
                note = "resumed from 3, identical" if ok else f"rc {proc.returncode}: {proc.stderr.strip()[-200:]}"
            elif command == "export":
                proc = run(cli("export", out, "--out", work / "walk.json"), work)
                warned = [ln for ln in proc.stderr.splitlines() if ln.startswith("warning: ")]
                ok = proc.returncode == 0 and len(warned) == 1 and "checkpoints/4" in warned[0] \
                    and "checkpoint step 3" in proc.stdout and not list(work.glob("walk.json.tmp"))
                note = warned[0][:140] if ok else f"rc {proc.returncode}: {proc.stderr.strip()[-200:]}"
            else:
                proc = run(cli("view", out, "--save", work / "v.rrd", "--seconds", "0.2", "--quiet"), work)
                warned = [ln for ln in proc.stderr.splitlines() if ln.startswith("warning: ")]
                ok = proc.returncode == 0 and len(warned) == 1 and "checkpoints/4" in warned[0] \
                    and (work / "v.rrd").is_file() and not list(work.glob(".v.*"))
                note = "warned, .rrd written" if ok else f"rc {proc.returncode}: {proc.stderr.strip()[-200:]}"
            record("corrupt", f"{kind}: {command}", ok, note)
    npz = work / "corrupt"
    shutil.rmtree(npz, ignore_errors=True)
    shutil.copytree(reference, npz)
    (npz / "demonstration.npz").write_bytes((npz / "demonstration.npz").read_bytes()[:200])
    proc = run(train_args(npz, "--resume", "--no-report"), work)
    record("corrupt", "demonstration.npz cut short: train --resume", proc.returncode == 0 and
           "rebuilding it from the recording" in proc.stdout and learned(npz) == want, f"rc {proc.returncode}")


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
            t0 = time.perf_counter()
            proc = run(argv(path), work)
            ok, line = one_line_error(proc)
            dt = time.perf_counter() - t0
            leftovers = [p.name for p in work.iterdir() if p.name.startswith((".o.", "o.")) or p.suffix == ".tmp"]
            record("paths", f"{command}: {case}", ok and not leftovers, f"{dt:.0f} s, {line[:120]}")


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
        ok, line = one_line_error(run(cli("train", path, "--out", work / "never"), work))
        record("inputs", case, ok and not (work / "never").exists(), line[:120])
    for case, setting in [("epsilon_deg = inf", "learning.epsilon_deg=.inf"),
                          ("a joint listed twice", "learning.joints=[left_knee_pitch,left_knee_pitch]"),
                          ("a huge seed", "seed=99999999999999999999"),
                          ("M = 10^6", "learning.num_policies=1000000")]:
        t0 = time.perf_counter()
        ok, line = one_line_error(run(train_args(work / "never", "--set", setting), work))
        record("inputs", case, ok and not (work / "never").exists() and time.perf_counter() - t0 < 120,
               f"{time.perf_counter() - t0:.0f} s, {line[:120]}")
    t0 = time.perf_counter()
    ok, line = one_line_error(run(cli("segment", "/dev/zero", "--format", "native"), work))
    record("inputs", "segment /dev/zero --format native", ok and time.perf_counter() - t0 < 60, line[:120])
    big = work / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(100 << 20)
    ok, line = one_line_error(run(cli("play", big, "--seconds", "0.1"), work))
    record("inputs", "a 100 MB motion file", ok, line[:120])
    # a second launch while one holds the directory's lock
    out = work / "locked"
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(reference, out)
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from mjx_imitation import rundir; "
                               "l = rundir.RunDir(sys.argv[1]).lock().acquire(); print('held', flush=True); "
                               "time.sleep(600)", str(out)], stdout=subprocess.PIPE, text=True, env=env(work))
    holder.stdout.readline()
    t0 = time.perf_counter()
    proc = run(train_args(out, "--resume"), work)
    holder.kill()
    holder.wait()
    ok, line = one_line_error(proc)
    record("inputs", "a second --resume on a locked directory", ok and f"pid {holder.pid}" in line
           and time.perf_counter() - t0 < 60, f"{time.perf_counter() - t0:.0f} s, {line[:120]}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--work", help="work directory (default: a temporary one, removed at the end)")
    p.add_argument("--quick", action="store_true", help="a few cases of each group (a smoke test)")
    p.add_argument("--groups", default="inputs,paths,corrupt,kill")
    args = p.parse_args(argv)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="mjx-reliability-"))
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    reference = work / "reference"
    if not (reference / "metrics.json").exists():
        shutil.rmtree(reference, ignore_errors=True)
        proc = run(train_args(reference), work)
        if proc.returncode != 0:
            print(proc.stdout[-2000:], proc.stderr[-2000:])
            return 1
    for group in args.groups.split(","):
        {"inputs": inputs, "paths": paths}.get(group, lambda w, r: None)(work, reference)
        if group == "corrupt":
            corrupt(work, reference, args.quick)
        if group == "kill":
            kills(work, reference, args.quick)
    clean = sum(r[2] for r in RESULTS)
    print(f"\ncases tried {len(RESULTS)}, cases clean {clean} ({time.perf_counter() - t0:.0f} s)")
    for group in dict.fromkeys(r[0] for r in RESULTS):
        rows = [r for r in RESULTS if r[0] == group]
        print(f"  {group}: {sum(r[2] for r in rows)} of {len(rows)} clean")
    for r in RESULTS:
        if not r[2]:
            print(f"  not clean: {r[0]}: {r[1]} ({r[3]})")
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if clean == len(RESULTS) else 1


if __name__ == "__main__":
    sys.exit(main())
