"""`make demo`: the main job, end to end, on data the project makes itself (CPU is fine).

1. The robot plays every repertoire motion (MuJoCo C: the five motions, the waves also in their
   second, sweeping style) and the stock walk in MJX.
2. The procedural demonstrator performs stand -> wave right -> walk -> bow -> wave left -> stand
   (a person of human proportions with sensor-like noise, written in the native format); the
   recording is segmented and recognised, and compared with the demonstrator's ground truth.
3. A small w_S sweep (configs/quick.yaml) learns the walk biased by the demonstrated walk, and the
   report draws the paper's Figs. 11-14, the summary figure and report.md.
4. Videos (MP4 + a PNG strip of key frames) of the stock walk and of the best learned walk.
5. Everything is logged to a rerun recording (.rrd) to look at with `rerun out/demo/demo.rrd`.
Outputs go to out/demo/; running it again resumes the training run instead of starting over.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mjx_imitation.cli import _common as cli_common  # noqa: E402  (quiet MJX import first)

cli_common.quiet_imports()

import numpy as np  # noqa: E402

from mjx_imitation import demonstrator, mocap, playback, plots, report, segmentation, train  # noqa: E402
from mjx_imitation.rundir import evaluation as run_evaluation  # noqa: E402

OUT = ROOT / "out" / "demo"


def _step(title: str) -> float:
    print(f"\n== {title}", flush=True)
    return time.perf_counter()


def play_repertoire() -> list[dict]:
    results = []
    programs = playback.Programs()  # one robot model for every play
    for name in playback.repertoire_names():
        r = playback.play(name, seconds=10.0 if name == "stand" else None, engine="mujoco",
                          programs=programs)
        results.append(r)
        steps = f", {r['steps']} steps" if r["steps"] is not None else ""
        fell = f"FELL at {r['fall_time_s']:.2f} s" if r["fell"] else "did not fall"
        print(f"  {name:<16} {r['sim_seconds']:5.1f} s: moved {r['distance_m']:+.3f} m, heading "
              f"{r['heading_deg']:+5.1f} deg{steps}, {fell}")
    r = playback.play("walk", steps=10, engine="mjx", programs=programs)
    results.append(r)
    print(f"  {'walk (MJX)':<16} {r['sim_seconds']:5.1f} s: walked {r['distance_m']:.3f} m in {r['steps']} steps, "
          f"heading {r['heading_deg']:+.1f} deg, {'FELL' if r['fell'] else 'did not fall'}")
    (OUT / "play.json").write_text(json.dumps(results, indent=2) + "\n")
    return results


def segment_demonstration() -> Path:
    demo = demonstrator.demonstrate(demonstrator.default_script(), seed=0)
    path, labels = demonstrator.write(OUT / "demonstration.csv", demo)
    print(f"  recording: {path} ({len(demo.time)} frames, {demo.time[-1]:.1f} s; ground truth {labels.name})")
    rec = mocap.read(path)
    res = segmentation.segment_recording(rec, segmentation.build_repertoire())
    (OUT / "segmentation.json").write_text(json.dumps(res.to_json(), indent=2) + "\n")
    for s in res.segments:
        extra = f", period {s.period:.2f} s ({s.period_source})" if s.period is not None else ""
        if s.module != s.motion:
            extra += f", style {s.module}"
        print(f"  {s.start:6.2f}-{s.end:6.2f} s  {s.motion:<11} S = {s.similarity:.3f}{extra}")
    truth = np.asarray(demo.label)[demo.valid] if hasattr(demo, "valid") else np.asarray(demo.label)
    n = min(len(truth), len(res.label))
    accuracy = float(np.mean(np.asarray(res.label[:n]) == truth[:n]))
    print(f"  frame-wise agreement with the demonstrator's ground truth: {100 * accuracy:.1f}%")
    plots.plot_segmentation([res], OUT / "segmentation.png", titles=["procedural demonstrator"])
    return path


def learn() -> Path:
    run = OUT / "run"
    train.train(ROOT / "configs" / "quick.yaml", run, resume=True, log=print)  # engine: auto (says which)
    run_evaluation.evaluate(run, log=lambda m: print(f"evaluate: {m}"))  # what the report shows beyond learning
    report.write_report(run)
    return run


def present_best_walk(run: Path) -> Path | None:
    """Export the best learned walk (the run export picks) and say plainly what it is: its own
    trial, the longer horizon, the robustness set, and how far learning moved it."""
    from mjx_imitation import export, rundir

    out = OUT / "learned_walk.json"
    try:
        s = export.export(run, out)
    except export.ExportRefusedError as err:
        print(f"  the best learned walk was not exported: {err}")
        return None
    doc = rundir.read_metrics(run)
    start = doc["per_run"]["distance"][s["run_index"]][0]
    trial, h = s["trial_seconds"], s["horizon"]
    fell = "falls" if s["fell"] else "does not fall"
    print(f"  best learned walk: {s['run']} -> {out}")
    print(f"  over its own {trial:g} s trial it walks {s['distance_m']:.3f} m and {fell} "
          f"(at the start of learning: {start:.3f} m)")
    if h["fell"]:
        print(f"  over {h['seconds']:g} s it falls at {h['fall_time_s']:g} s: this small sweep learned on "
              f"{trial:g} s trials only, and its walk is not stable beyond them")
    else:
        print(f"  over {h['seconds']:g} s it keeps walking ({h['distance_m']:.3f} m)")
    print(f"  robustness set: {s['robustness_summary']}")
    gain = s["distance_m"] - start
    if abs(gain) < 0.01:
        print(f"  learning moved its distance by {gain:+.3f} m: the quick sweep (M = 15, 6 updates) is too "
              "small to learn much; configs/improved.yaml is the experiment at full scale")
    return out


def render_walks(run: Path, recording: Path) -> list[Path]:
    """The stock walk and the best learned walk (the one `export` would write) as MP4 + PNG, and
    the demonstration: the robot playing each recognised motion, the person's skeleton beside."""
    try:
        from mjx_imitation.viz import render, render_recording
    except ImportError as err:  # the render extra is optional: say why and carry on
        print(f"  videos skipped: {err}")
        return []
    written = []
    for source, name, kwargs in [("walk", "stock_walk.mp4", {}), (run, "learned_walk.mp4", {})]:
        try:
            src, result = render.render(source, OUT / name, **kwargs)
        except Exception as err:  # no GL library: the message says what to install
            print(f"  {name} skipped: {err}")
            continue
        written += [OUT / name, (OUT / name).with_suffix(".png")]
        print(f"  {OUT / name} ({src.label})")
    out = OUT / "demonstration.mp4"
    try:
        result = render_recording.render_recording(recording, out)
    except Exception as err:  # no GL library: the message says what to install
        print(f"  {out.name} skipped: {err}")
        return written
    motions = ", ".join(seg["motion"] for seg in result.segments)
    print(f"  {out} (the demonstration: {motions})")
    return written + [out, out.with_suffix(".png")]


def log_rerun(recording: Path, run: Path) -> Path | None:
    try:
        from mjx_imitation import viz

        out = OUT / "demo.rrd"
        viz.save([recording, run], out)
        return out
    except Exception as err:  # the viewer is optional: say why and carry on
        print(f"  rerun recording skipped: {err}")
        return None


def main() -> int:
    from mjx_imitation import xla_cpu

    xla_cpu.configure()  # the XLA:CPU LAPACK deadlock fix, before any JAX computation
    OUT.mkdir(parents=True, exist_ok=True)
    t0 = _step("1. The robot's repertoire (MuJoCo C), and the stock walk in MJX (compiles once)")
    results = play_repertoire()
    print(f"  ({time.perf_counter() - t0:.0f} s)")
    t0 = _step("2. Segmentation and recognition of a demonstration by the procedural demonstrator")
    recording = segment_demonstration()
    print(f"  ({time.perf_counter() - t0:.0f} s)")
    t0 = _step("3. Learning to walk biased by the demonstration: a small w_S sweep (configs/quick.yaml)")
    run = learn()
    exported = present_best_walk(run)
    print(f"  ({time.perf_counter() - t0:.0f} s)")
    t0 = _step("4. Videos of the stock walk, the best learned walk and the demonstration (MuJoCo's "
               "offscreen renderer)")
    videos = render_walks(run, recording)
    print(f"  ({time.perf_counter() - t0:.0f} s)")
    t0 = _step("5. A rerun recording of the demonstration, its segmentation and the learned walks")
    rrd = log_rerun(recording, run)
    print(f"  ({time.perf_counter() - t0:.0f} s)")
    print("\n== Where to look")
    for p in [OUT / "play.json", OUT / "segmentation.json", OUT / "segmentation.png",
              run / "report.md", *sorted(run.glob("fig*.png")), run / "metrics.json",
              *([exported] if exported else []), *videos]:
        print(f"  {p}")
    if rrd:
        print(f"  {rrd}   (open with: .venv/bin/rerun {rrd})")
    return 0 if not any(r["fell"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
