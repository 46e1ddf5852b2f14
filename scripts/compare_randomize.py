"""Domain randomisation while learning, against plain learning: one declared comparison.

    python scripts/compare_randomize.py OUT [--config configs/improved.yaml] [--set KEY=VALUE ...]

Two launches of the same config at w_S = 0.6 (5 runs, no controls, no baseline), the second with
``randomize.enabled: true`` (each perturbed trial under its own friction, gain, mass, delay and
start noise; the config's ``randomize:`` ranges): OUT/plain and OUT/randomized. Training stores
every run's final walk replayed over the robustness set (``evaluate_robustness``), and the
declared test, fixed before the data (``claims.randomization_claims``), judges them: fewer falls
over the set with randomisation, at no more than 10% less distance. Writes OUT/comparison.json,
OUT/comparison.md and OUT/comparison.png (each run's final walk: fall fraction against distance
over the set).

A launch that already finished is kept; one interrupted (Ctrl-C, SIGTERM, a kill) is resumed by
running the same command again. ``--set`` overrides go to both launches (e.g. a quick look:
``--set learning.num_updates=3 --set learning.num_policies=10 --set trial.walking_steps=4``).
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
from pathlib import Path

from mjx_imitation import claims
from mjx_imitation.rundir import files as rundir_files
from mjx_imitation.report import declared as report_declared

COMMON = ["sweep.w_s=[0.6]", "sweep.controls=[]", "sweep.baseline=false", "evaluate_robustness=true"]
GROUPS = (("plain", "randomize.enabled=false"), ("randomized", "randomize.enabled=true"))


def launch(config: str, out: Path, overrides: list[str]) -> dict:
    """Train (or resume, or keep) one group; returns its metrics.json document."""
    metrics = out / "metrics.json"
    if metrics.exists():
        doc = json.loads(metrics.read_text())
        done = doc.get("completed_updates") == doc.get("num_updates")
        if done and (doc.get("robustness") or {}).get("per_run"):
            print(f"{out}: complete, kept", flush=True)
            return doc
    cmd = [sys.executable, "-m", "mjx_imitation", "train", config, "--out", str(out), "--no-report"]
    if (out / "config.yaml").exists():
        cmd.append("--resume")
    for o in overrides:
        cmd += ["--set", o]
    print("$ " + " ".join(cmd), flush=True)
    # The launch runs in its own process group, and a Ctrl-C or SIGTERM here reaches it once, as SIGINT:
    # it checkpoints, and the same command resumes it.
    proc = subprocess.Popen(cmd, start_new_session=True)
    forward = lambda signum, frame: proc.send_signal(signal.SIGINT)
    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        rc = proc.wait()
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
    if rc != 0:
        raise SystemExit(f"{out}: training stopped (exit {rc}); run the same command again to resume")
    return json.loads(metrics.read_text())


def per_run(doc: dict) -> dict:
    rob = doc["robustness"]["per_run"]
    return {"fall_fraction": rob["fall_fraction"], "distance_mean_m": rob["distance_mean_m"],
            "conditions": doc["robustness"]["conditions"], "seconds": doc["robustness"]["seconds"]}


def figure(docs: dict, path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.5, 4.0), layout="constrained")
    ax = fig.add_subplot()
    for (name, doc), marker in zip(docs.items(), "os"):
        r = per_run(doc)
        ax.scatter(r["distance_mean_m"], r["fall_fraction"], marker=marker, label=name, s=40)
    ax.set_xlabel("distance over the robustness set, mean (m)")
    ax.set_ylabel("fall fraction over the robustness set")
    ax.set_title("final walks, w_S = 0.6, one point per run")
    ax.legend()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--config", default="configs/improved.yaml")
    ap.add_argument("--set", action="append", default=[], dest="overrides", metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    docs = {}
    for name, flag in GROUPS:
        docs[name] = launch(args.config, args.out / name, COMMON + [flag] + args.overrides)
    result = claims.randomization_claims(docs["plain"], docs["randomized"])
    c = result[0]
    summary = {"config": args.config, "overrides": args.overrides, "declared": c.declared,
               "verdict": c.verdict, "why": c.why, "p_holm": c.p_holm, "p_reverse_holm": c.p_reverse_holm,
               "tests": [{"text": t.text, "estimate": t.estimate, "p": t.p, "p_reverse": t.p_reverse,
                          "no_evidence": t.no_evidence} for t in c.tests],
               "groups": {n: per_run(d) for n, d in docs.items()}}
    rundir_files.write_json_atomic(args.out / "comparison.json", summary)  # NaN p-values: null
    lines = ["# Domain randomisation while learning, against plain learning", "",
             f"`{args.config}` at w_S = 0.6, {len(docs['plain']['runs'])} runs a group"
             + (f", with {' '.join('--set ' + o for o in args.overrides)}" if args.overrides else "") + ".", ""]
    lines += report_declared.family_lines("## The declared test", result)
    lines += ["## Per run: final walk over the robustness set", "",
              "| group | run | fall fraction | distance mean (m) |", "|---|---|---|---|"]
    for name, doc in docs.items():
        r = per_run(doc)
        for i, (f, d) in enumerate(zip(r["fall_fraction"], r["distance_mean_m"])):
            lines.append(f"| {name} | {i} | {f:.3f} | {d:.3f} |")
    lines += ["", "![fall fraction against distance](comparison.png)", ""]
    rundir_files.write_text_atomic(args.out / "comparison.md", "\n".join(lines))
    figure(docs, args.out / "comparison.png")
    print(f"R1: {c.verdict}" + (f" ({c.why})" if c.why else "") + f"; {args.out / 'comparison.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
