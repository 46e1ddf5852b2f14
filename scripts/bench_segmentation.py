"""Benchmark of motion segmentation on real people, period accuracy and speed.

    JAX_PLATFORMS=cpu .venv/bin/python scripts/bench_segmentation.py [--data DIR] [--json OUT]
        [--rows] [--modules a,b,...] [--set KEY=VALUE ...] [--no-speed] [--quiet]

1. Recognition: every file named in ``DIR/labels.csv`` and ``DIR/extra_labels.csv`` (DIR defaults
   to ``../shared/data/mocap`` next to the repository) is segmented once, whole, with the default
   :class:`~mjx_imitation.segmentation.SegmentationConfig`; frames inside rows labelled stand,
   walk, bow, wave_right, wave_left or wave_both are scored (label ranges are inclusive and in
   the reader's ``source_frame`` units, which are the label files' units: UTKinect frame
   numbers, 0-based frame / row indices elsewhere). A wave_both frame counts as correct when it is
   labelled wave_right or wave_left. For the Kinect sets (utkinect, msr3d, msrc12) files holding
   wave_right rows are also segmented MIRRORED (``Recording.mirrored()``) and those rows scored
   as wave_left. Prints a confusion matrix, frame-wise accuracy, per-motion recall and its mean
   over stand/walk/bow/wave_right/wave_left, overall and per dataset. A repertoire frame
   labelled ``unknown`` counts as wrong.
   Motions the robot does not have: the frames of every row labelled other, bend or
   jog_in_place (each file segmented once, not mirrored) are scored by the fraction labelled
   ``unknown`` (what the robot should not imitate), overall, per motion, per dataset, and by
   what the other frames were labelled.
2. Period: on every walk / wave row, the median period tau_m the segmentation reports over the
   row's frames against an independent estimate from the raw joint tracks: the spectral peak of
   the forward distance between the ankles (walk: one cycle per stride) or of the waving wrist's
   sideways position in the hip frame (waves), searched over 0.25-3 s periods. Coverage is also
   reported over the clips where Eq. 3 can work at all: those holding >= 3 cycles of a raw period
   inside the searched [min_period_s, max_period_s].
3. Speed: segmentation of a 10-minute, 30 Hz demonstrator recording (segment_recording, after a
   warm-up call that compiles), as x real time, with the number of CPU cores.

    JAX_PLATFORMS=cpu .venv/bin/python scripts/bench_segmentation.py --long [FRAMES]
        [--long-format npz,csv] [--long-dir DIR] [--json OUT]

4. Long recordings (``--long``, alone): a real recording (UTKinect s01_e01, resampled to 30 Hz)
   tiled to FRAMES frames (default 1,000,000: 9.3 h), written as a native NPZ and / or CSV, and
   segmented by ``mjx-imitation segment FILE --json OUT`` in a fresh process each: its wall time
   (x real time, reading, compiling and writing the JSON included) and peak RSS (the child's
   ``ru_maxrss``), the frames labelled and the segments found.

5. Generalisation (``--lopo``, alone): leave-one-person-out and leave-one-dataset-out, every
   rule and open-set threshold chosen inside the fold (``scripts/bench_lopo.py``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mjx_imitation import demonstrator as dm  # noqa: E402
from mjx_imitation import mocap, segmentation as sg  # noqa: E402
from mjx_imitation.cli import _common as cli_common  # noqa: E402
from mjx_imitation.mocap.recording import Recording, robot_frame_np  # noqa: E402
from mjx_imitation.skeleton import JOINT_INDEX  # noqa: E402

MOTIONS = ("stand", "walk", "bow", "wave_right", "wave_left")
EVAL = MOTIONS + ("wave_both",)
NON_REPERTOIRE = ("other", "bend", "jog_in_place")  # rows of motions the robot does not have
KINECT = ("utkinect", "msr_action3d", "msrc12")  # dataset folders of Kinect-style sets


def dataset_of(file: str) -> str:
    return file.split("/")[0]


def read_labels(data: Path) -> dict[str, list[tuple[str, int, int]]]:
    rows: dict[str, list] = defaultdict(list)
    for name in ("labels.csv", "extra_labels.csv"):
        p = data / name
        if not p.exists():
            continue
        with open(p, newline="") as f:
            for r in csv.DictReader(f):
                rows[r["file"]].append((r["motion"], int(r["start_frame"]), int(r["end_frame"])))
    return rows


def correct(truth: str, pred: str) -> bool:
    if truth == "wave_both":
        return pred in ("wave_right", "wave_left")
    return truth == pred


def spectral_period(x: np.ndarray, rate: float, lo: float = 0.25, hi: float = 3.0) -> float:
    """Period (s) of the strongest spectral peak of x (detrended, Hann, zero-padded)."""
    x = np.asarray(x, float)
    if len(x) < 8:
        return float("nan")
    t = np.arange(len(x))
    x = x - np.polyval(np.polyfit(t, x, 1), t)
    x = x * np.hanning(len(x))
    n = 1 << int(np.ceil(np.log2(len(x) * 16)))
    spec = np.abs(np.fft.rfft(x, n))
    freqs = np.fft.rfftfreq(n, 1.0 / rate)
    band = (freqs >= 1.0 / hi) & (freqs <= 1.0 / lo)
    if not band.any():
        return float("nan")
    k = np.flatnonzero(band)[np.argmax(spec[band])]
    if 0 < k < len(spec) - 1:
        y0, y1, y2 = spec[k - 1], spec[k], spec[k + 1]
        den = y0 - 2 * y1 + y2
        d = 0.5 * (y0 - y2) / den if den < 0 else 0.0
    else:
        d = 0.0
    return float(1.0 / ((k + d) * (freqs[1] - freqs[0])))


def raw_period(rec: Recording, motion: str, rate: float = 30.0) -> float:
    """Independent period estimate from raw joint tracks (not link postures)."""
    res = rec.resample(rate)
    origin, rot = robot_frame_np(res.joints)
    local = np.einsum("tij,tkj->tki", rot, res.joints - origin[:, None, :])
    if motion == "walk":
        sig = local[:, JOINT_INDEX["ANKLE_LEFT"], 1] - local[:, JOINT_INDEX["ANKLE_RIGHT"], 1]
    elif motion == "wave_left":
        sig = local[:, JOINT_INDEX["WRIST_LEFT"], 0]
    else:  # wave_right, wave_both: the right wrist sideways
        sig = local[:, JOINT_INDEX["WRIST_RIGHT"], 0]
    return spectral_period(sig, rate)


LONG_SOURCE = "utkinect/joints/joints_s01_e01.txt"


def tiled_recording(data: Path, frames: int, rate_hz: float = 30.0):
    """(time [F] s, joints [F, 16, 3] m, z up): the real recording LONG_SOURCE resampled to
    ``rate_hz`` and repeated end to end, its clock running on, to ``frames`` frames."""
    base = mocap.read(data / LONG_SOURCE).resample(rate_hz)
    reps = -(-frames // len(base))
    joints = np.concatenate([base.joints] * reps)[:frames]
    return base.time[0] + np.arange(frames) / rate_hz, joints


def run_measured(cmd: list[str]) -> tuple[int, float, float, float, str]:
    """(exit code, wall s, peak RSS MB, CPU s, stderr) of ``cmd`` in a fresh process (its own
    ``ru_maxrss`` and user + system time, from os.wait4)."""
    import subprocess

    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = proc.stderr.read().decode(errors="replace")
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, wall, usage.ru_maxrss / 1024.0, usage.ru_utime + usage.ru_stime, err


def long_bench(args) -> int:
    import shutil
    import tempfile

    frames = args.long
    rate = 30.0
    work = Path(args.long_dir) if args.long_dir else Path(tempfile.mkdtemp(prefix="mjx-long-"))
    work.mkdir(parents=True, exist_ok=True)
    t, j = tiled_recording(Path(args.data), frames, rate)
    seconds = frames / rate
    result = {"frames": frames, "rate_hz": rate, "recording_s": seconds, "source": LONG_SOURCE,
              "cpu_cores": os.cpu_count(), "runs": []}
    try:
        for fmt in args.long_format.split(","):
            path = work / f"long_{frames}.{fmt}"
            mocap.write_native(path, t, j)
            out = work / f"long_{frames}.{fmt}.json"
            cmd = [sys.executable, "-m", "mjx_imitation", "segment", str(path), "--json", str(out)]
            rc, wall, rss, cpu, err = run_measured(cmd)
            run = {"format": fmt, "file_mb": path.stat().st_size / 2**20, "exit_code": rc,
                   "seconds": wall, "x_real_time": seconds / wall, "peak_rss_mb": rss,
                   "cpu_seconds": cpu}
            if rc == 0:
                doc = json.loads(out.read_text())
                labels = [f["label"] for f in doc["frames"]]
                run["frames_labelled"] = sum(lab is not None for lab in labels)
                run["segments"] = len(doc["segments"])
                run["labels"] = {m: labels.count(m) for m in sorted(set(labels) - {None})}
            else:
                run["stderr"] = err.strip().splitlines()[-1:] if err.strip() else []
            result["runs"].append(run)
            print(f"{fmt}: {frames} frames ({seconds / 3600:.1f} h at {rate:g} Hz, "
                  f"{run['file_mb']:.0f} MB): exit {rc}, {wall:.1f} s = {seconds / wall:.0f}x real "
                  f"time, peak RSS {rss:.0f} MB, CPU {cpu:.1f} s"
                  + (f", {run['segments']} segments" if rc == 0 else f": {run['stderr']}"))
            path.unlink()
            out.unlink(missing_ok=True)
    finally:
        if not args.long_dir:
            shutil.rmtree(work, ignore_errors=True)
    cli_common.write_json(result, args.json, echo=False)
    return 0 if all(r["exit_code"] == 0 for r in result["runs"]) else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "mocap"))
    ap.add_argument("--json", help="write the summary JSON here")
    ap.add_argument("--long", type=int, nargs="?", const=1_000_000, metavar="FRAMES",
                    help="only the long-recording benchmark: a real recording tiled to FRAMES "
                    "frames at 30 Hz (default 1000000), segmented by the command line")
    ap.add_argument("--long-format", default="npz,csv",
                    help="native formats to write and segment (comma-separated: npz, csv)")
    ap.add_argument("--long-dir", help="where to write the long recordings (default: a temporary "
                    "directory, removed)")
    ap.add_argument("--lopo", action="store_true",
                    help="only the leave-one-person-out and leave-one-dataset-out evaluation "
                    "(scripts/bench_lopo.py; --json docs/bench/segmentation_lopo.json)")
    ap.add_argument("--no-speed", action="store_true", help="skip the speed benchmark")
    ap.add_argument("--modules", help="comma-separated repertoire modules (default: every via-point "
                    "file), e.g. to score without the second wave styles")
    ap.add_argument("--rows", action="store_true",
                    help="also print every labelled row's recall and what its frames were labelled")
    ap.add_argument("--quiet", action="store_true", help="no per-file progress on stderr")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a SegmentationConfig field (ablations), e.g. window_s=2.0; "
                    "null for None, a comma for a tuple (speeds=0.8,1.0)")
    args = ap.parse_args(argv)
    if args.long:
        return long_bench(args)
    if args.lopo:
        from bench_lopo import main as lopo_main

        return lopo_main(["--data", args.data] + (["--json", args.json] if args.json else []))
    data = Path(args.data)
    labels = read_labels(data)
    if not labels:
        print(f"no label files in {data}", file=sys.stderr)
        return 1
    over = {}
    for kv in args.set:
        k, v = kv.split("=", 1)
        if v == "null":
            over[k] = None
        elif "," in v:
            over[k] = tuple(float(x) for x in v.split(","))
        elif v.isdigit():
            over[k] = int(v)
        else:
            try:
                over[k] = float(v)
            except ValueError:  # a string option, e.g. link_weights=none
                over[k] = v
    cfg = sg.SegmentationConfig(**over)
    print(f"config: {cfg}", file=sys.stderr)
    t0 = time.time()
    rep = sg.build_repertoire(args.modules.split(",") if args.modules else None)
    print(f"repertoire {rep.names} built in {time.time() - t0:.1f} s", file=sys.stderr)

    conf = defaultdict(lambda: defaultdict(int))  # truth -> pred -> frames
    per_ds = defaultdict(lambda: defaultdict(lambda: [0, 0]))  # ds -> truth -> [ok, n]
    periods = []
    errors = []
    row_results = []  # one entry per scored label row (and per mirrored copy)
    novel = defaultdict(lambda: defaultdict(int))  # (motion, dataset) -> pred -> frames
    files = sorted(labels)
    for i, file in enumerate(files):
        rows = [r for r in labels[file] if r[0] in EVAL + NON_REPERTOIRE]
        if not rows:
            continue
        path = data / file
        if not path.exists():
            continue
        ds = dataset_of(file)
        try:
            rec = mocap.read(path)
        except Exception as e:  # noqa: BLE001 - report and go on
            errors.append(f"{file}: {e}")
            continue
        variants = [(rec, {})]
        if ds in KINECT and any(r[0] == "wave_right" for r in rows):
            variants.append((rec.mirrored(), {"wave_right": "wave_left"}))
        for v, remap in variants:
            try:
                res = sg.segment_recording(v, rep, cfg)
            except Exception as e:  # noqa: BLE001
                errors.append(f"{file}{' (mirrored)' if remap else ''}: {e}")
                continue
            for motion, a, b in rows:
                if remap and motion not in remap:
                    continue
                truth = remap.get(motion, motion)
                sel = (res.source_frame >= a) & (res.source_frame <= b)
                hist = defaultdict(int)
                for pred in res.label[sel]:
                    hist[pred or "none"] += 1
                if truth in NON_REPERTOIRE:
                    row_results.append({
                        "file": file, "motion": truth, "start": a, "end": b,
                        "frames": int(sel.sum()),
                        "unknown": hist.get(sg.UNKNOWN, 0) / max(sel.sum(), 1),
                        "predicted": dict(hist),
                    })  # fmt: skip
                    for pred, n in hist.items():
                        novel[(truth, ds)][pred] += n
                    continue
                row_results.append({
                    "file": file + (" (mirrored)" if remap else ""), "motion": truth,
                    "start": a, "end": b, "frames": int(sel.sum()),
                    "recall": (sum(n for p, n in hist.items() if correct(truth, p)) / max(sel.sum(), 1)),
                    "predicted": dict(hist),
                })  # fmt: skip
                for pred, n in hist.items():
                    conf[truth][pred] += n
                    s = per_ds[ds][truth]
                    s[0] += n * int(correct(truth, pred))
                    s[1] += n
                if truth in ("walk", "wave_right", "wave_left", "wave_both") and sel.sum() >= 8:
                    tau = res.analysis["tau"]
                    t_res = res.analysis["time"]
                    tsel = (t_res >= res.time[sel][0]) & (t_res <= res.time[sel][-1])
                    p_use = tau[tsel][np.isfinite(tau[tsel])]
                    est = np.nanmedian(p_use) if len(p_use) else float("nan")
                    clip = v.between_source_frames(a, b)
                    ref = raw_period(clip, truth)
                    cycles = clip.duration / ref if np.isfinite(ref) and ref > 0 else 0.0
                    periods.append({
                        "duration_s": float(clip.duration), "raw_cycles": float(cycles),
                        "file": file + (" (mirrored)" if remap else ""), "motion": truth,
                        "tau_m": None if not np.isfinite(est) else float(est),
                        "raw": None if not np.isfinite(ref) else float(ref),
                        "error_pct": (float(100 * abs(est / ref - 1))
                                      if np.isfinite(est) and np.isfinite(ref) else None),
                    })  # fmt: skip
        if not args.quiet:
            print(f"[{i + 1}/{len(files)}] {file}", file=sys.stderr)

    def summary(counts):
        rec_ = {}
        tot_ok = tot_n = 0
        for m in EVAL:
            ok, n = counts.get(m, (0, 0))
            if n:
                rec_[m] = ok / n
            tot_ok += ok
            tot_n += n
        mean = [rec_[m] for m in MOTIONS if m in rec_]
        return {
            "frames": tot_n,
            "accuracy": tot_ok / tot_n if tot_n else None,
            "recall": rec_,
            "mean_recall": float(np.mean(mean)) if mean else None,
            "frames_per_motion": {m: counts[m][1] for m in EVAL if m in counts},
        }

    overall = defaultdict(lambda: [0, 0])
    for ds in per_ds:
        for m, (ok, n) in per_ds[ds].items():
            overall[m][0] += ok
            overall[m][1] += n
    def unknown_summary(keys):
        hist = defaultdict(int)
        for key in keys:
            for pred, n in novel[key].items():
                hist[pred] += n
        n = sum(hist.values())
        return {"frames": n, "unknown": hist.get(sg.UNKNOWN, 0),
                "unknown_fraction": hist.get(sg.UNKNOWN, 0) / n if n else None,
                "predicted": dict(sorted(hist.items(), key=lambda x: -x[1]))}

    keys = sorted(novel)
    result = {
        "overall": summary(overall),
        "per_dataset": {ds: summary(per_ds[ds]) for ds in sorted(per_ds)},
        "confusion": {t: dict(conf[t]) for t in EVAL if t in conf},
        "non_repertoire": {
            **unknown_summary(keys),
            "per_motion": {m: unknown_summary([k for k in keys if k[0] == m])
                           for m in NON_REPERTOIRE if any(k[0] == m for k in keys)},
            "per_dataset": {ds: unknown_summary([k for k in keys if k[1] == ds])
                            for ds in sorted({k[1] for k in keys})},
        },
        "config": {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)},
        "errors": errors,
        "rows": row_results,
    }
    # print
    preds = list(MOTIONS) + sorted({p for t in conf for p in conf[t]} - set(MOTIONS))
    print("\nconfusion matrix (rows: truth, columns: predicted, frames)")
    print(f"{'':>11}" + "".join(f"{p:>11}" for p in preds))
    for t in EVAL:
        if t in conf:
            print(f"{t:>11}" + "".join(f"{conf[t].get(p, 0):>11}" for p in preds))
    for name, s in [("overall", result["overall"])] + list(result["per_dataset"].items()):
        rec_ = ", ".join(f"{m} {v:.3f}" for m, v in s["recall"].items())
        print(f"{name:>10}: frames {s['frames']}, accuracy {s['accuracy']:.3f}, "
              f"mean recall {s['mean_recall'] if s['mean_recall'] is None else round(s['mean_recall'], 3)}"
              f" | recall: {rec_}")  # fmt: skip
    nr = result["non_repertoire"]
    if nr["frames"]:
        def line(name, u):
            top = ", ".join(f"{p} {n}" for p, n in u["predicted"].items())
            return (f"{name:>12}: frames {u['frames']}, unknown {u['unknown_fraction']:.3f}"
                    f" | {top}")
        print(f"\nmotions the robot does not have ({', '.join(NON_REPERTOIRE)} rows): fraction of "
              "frames labelled unknown")
        print(line("overall", nr))
        for name, u in list(nr["per_motion"].items()) + list(nr["per_dataset"].items()):
            print(line(name, u))
    if args.rows:
        print("\nnon-repertoire rows (most imitated first): unknown, frames, file, truth [start, end]"
              " -> predicted frames")
        for r in sorted((r for r in row_results if "unknown" in r), key=lambda r: r["unknown"]):
            hist = ", ".join(f"{p} {n}" for p, n in sorted(r["predicted"].items(), key=lambda x: -x[1]))
            print(f"  {r['unknown']:.2f} {r['frames']:>5} {r['file']} {r['motion']} "
                  f"[{r['start']}, {r['end']}] -> {hist}")
        print("\nrows (worst first): recall, frames, file, truth [start, end] -> predicted frames")
        for r in sorted((r for r in row_results if "recall" in r), key=lambda r: r["recall"]):
            hist = ", ".join(f"{p} {n}" for p, n in sorted(r["predicted"].items(), key=lambda x: -x[1]))
            print(f"  {r['recall']:.2f} {r['frames']:>5} {r['file']} {r['motion']} "
                  f"[{r['start']}, {r['end']}] -> {hist}")
    errs = [p["error_pct"] for p in periods if p["error_pct"] is not None]
    result["period"] = {
        "clips": periods,
        "compared": len(errs),
        "no_estimate": len(periods) - len(errs),
        "median_error_pct": float(np.median(errs)) if errs else None,
        "mean_error_pct": float(np.mean(errs)) if errs else None,
        "within_10pct": float(np.mean(np.asarray(errs) <= 10)) if errs else None,
    }
    by_m = defaultdict(list)
    for p in periods:
        if p["error_pct"] is not None:
            by_m[p["motion"]].append(p["error_pct"])
    result["period"]["median_error_pct_by_motion"] = {m: float(np.median(v)) for m, v in by_m.items()}
    # coverage where Eq. 3 can work at all: the clip holds >= 3 cycles of the raw estimate and
    # that estimate is inside the searched range (a window must hold two cycles)
    lo, hi = cfg.min_period_s, cfg.max_period_s
    meas = [p for p in periods if p["raw"] is not None and p["raw_cycles"] >= 3 and lo <= p["raw"] <= hi]
    found = [p for p in meas if p["tau_m"] is not None]
    result["period"]["measurable"] = {
        "clips": len(meas), "with_tau_m": len(found),
        "within_10pct": (float(np.mean([p["error_pct"] <= 10 for p in found])) if found else None),
        "median_error_pct": (float(np.median([p["error_pct"] for p in found])) if found else None),
    }  # fmt: skip
    print(f"\nperiod: {len(errs)} clips compared ({len(periods) - len(errs)} without an estimate), "
          f"median error {result['period']['median_error_pct']:.1f} %, "
          f"within 10 %: {100 * result['period']['within_10pct']:.0f} % of clips; by motion "
          + ", ".join(f"{m} {np.median(v):.1f} % (n={len(v)})" for m, v in by_m.items()))
    ms = result["period"]["measurable"]
    print(f"period, clips holding >= 3 raw cycles of a period in [{lo:g}, {hi:g}] s: {ms['clips']}, "
          f"tau_m found on {ms['with_tau_m']}"
          + (f", median error {ms['median_error_pct']:.1f} %, within 10 %: "
             f"{100 * ms['within_10pct']:.0f} %" if found else ""))
    if errors:
        print("\nerrors:\n  " + "\n  ".join(errors))

    if not args.no_speed:
        demo = dm.demonstrate(dm.default_script() * 22, seed=1)
        n = int(600 * 30)
        rec = Recording(path="demo-10min", format="native", time=demo.time[:n],
                        joints=demo.joints[:n], source_frame=np.arange(n),
                        confidence=np.ones((n, 16)))  # fmt: skip
        sg.segment_recording(rec, rep, cfg)  # compile
        times = []
        for _ in range(3):
            t1 = time.perf_counter()
            r = sg.segment_recording(rec, rep, cfg)
            times.append(time.perf_counter() - t1)
        best = min(times)
        acc = float(np.mean(r.label == demo.label[:n]))
        result["speed"] = {
            "recording_s": 600.0, "rate_hz": 30.0, "seconds": best,
            "x_real_time": 600.0 / best, "cpu_cores": os.cpu_count(),
            "demonstrator_frame_accuracy": acc,
        }  # fmt: skip
        print(f"\nspeed: 10 min at 30 Hz segmented in {best:.3f} s = {600 / best:.0f}x real time "
              f"on {os.cpu_count()} CPU cores (demonstrator frame accuracy {acc:.3f})")
    cli_common.write_json(result, args.json, echo=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
