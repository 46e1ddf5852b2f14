"""Leave-one-person-out and leave-one-dataset-out evaluation of recognition on the shared recordings.

    JAX_PLATFORMS=cpu .venv/bin/python scripts/bench_lopo.py [--data DIR] [--json OUT]

(also ``scripts/bench_segmentation.py --lopo``). The labelled rows and scoring are those of
``scripts/bench_segmentation.py`` (mirrored copies of the Kinect files with wave_right rows
included, scored as wave_left, in their person's group). Each recording is segmented once by the
jitted core with the default :class:`~mjx_imitation.segmentation.SegmentationConfig`; what is
chosen per fold is then applied in numpy, as :func:`~mjx_imitation.segmentation.segment_recording`
does after the core:

* which of the four whole-recording unknown rules of :mod:`mjx_imitation.segmentation.unknown_rules`
  are on
  (travel, deep bow, hands in front, seated bow: 16 subsets), and
* an open-set decision on the core's per-frame output: none, the best module's Eq. 2 S below a
  threshold, or the margin between the best module's score and the best score of another motion
  below a threshold (``SIM_GRID``, ``MARGIN_GRID``),

then the two-hand wave rule (:mod:`mjx_imitation.segmentation.two_hand_wave`, always on) and the
``min_segment_s`` merge. In each fold the combination maximising the balanced recall of
the training people (the mean of the stand, walk, bow, wave_right, wave_left and wave_both
recalls and the unknown recall of the non-repertoire frames, pooled over the training people) is chosen and
applied to the held-out person. The core's own thresholds (unknown_similarity,
unknown_link_similarity, unknown_forearm_level, unknown_thigh_forward) stay at their defaults in
every fold: they are constants chosen once on the pooled recordings, so for them this is a
per-person evaluation, not a refit. ``fixed`` is the default pipeline (all rules, no open-set
threshold) scored per person the same way.

Person: UTKinect ``sNN``, MSR Action3D ``sNN``, MSRC-12 ``pNN`` (the file's last field), NTU
``Pppp``, the BVH sets by their source (``dataset-1``, ``dataset-2``, CMU subject ``131``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import re
import sys
import time
from collections import defaultdict
from pathlib import Path

import jax
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from bench_segmentation import (EVAL, KINECT, MOTIONS, NON_REPERTOIRE, correct,  # noqa: E402
                                dataset_of, read_labels)
from mjx_imitation import mocap, segmentation as sg  # noqa: E402
from mjx_imitation.cli import _common as cli_common  # noqa: E402
from mjx_imitation.segmentation import segments  # noqa: E402
from mjx_imitation.segmentation import unknown_rules as ur  # noqa: E402
from mjx_imitation.segmentation.two_hand_wave import (  # noqa: E402
    one_hand_label, two_hand_frames, two_hand_waves,
)

RULES = ("travel", "deep_bow", "hands_front", "seated_bow")
SIM_GRID = (0.2, 0.25, 0.3, 0.35, 0.4)
MARGIN_GRID = (0.01, 0.02, 0.04, 0.06, 0.1)
OPEN_SET = (("none", None),) + tuple(("similarity", v) for v in SIM_GRID) + tuple(
    ("margin", v) for v in MARGIN_GRID)
COMBOS = [(rules, os_) for rules in itertools.product((False, True), repeat=len(RULES))
          for os_ in OPEN_SET]
DEFAULT = ((True,) * len(RULES), ("none", None))


def person_of(file: str) -> str:
    ds, name = dataset_of(file), Path(file).stem
    if ds in ("utkinect", "msr_action3d"):
        return ds + "/" + re.search(r"s\d+", name.split("joints_")[-1]).group(0)
    if ds == "msrc12":
        return ds + "/" + name.split("_")[-1]
    if ds == "ntu":
        return ds + "/" + re.search(r"P\d+", name).group(0)
    return f"{ds}/{name.split('_')[0]}"


def core_pass(rec, rep, cfg):
    """(core output dict [T], rule masks {name: [T] bool}, margin [T], grid index of every
    source frame [F]) of one recording in one piece."""
    phi, mask, res = sg.human_link_postures(rec, cfg)
    t_len = len(phi)
    phi_p, mask_p = sg.pad_to(phi, mask, sg.bucket_length(t_len))
    out = jax.device_get(sg.segment_arrays(phi_p, mask_p, rep, cfg))
    out = {k: np.asarray(v)[:t_len] for k, v in out._asdict().items()}
    lab = out["label"]
    m = ur.frame_measures(phi, res.joints, mask)
    w = max(1, int(round(cfg.unknown_window_s * cfg.rate_hz)))
    travel = ur.travel_speed(m.pelvis_xy, mask, cfg.rate_hz, cfg.unknown_travel_window_s)
    masks = {
        "travel": ur.walk_without_travel(lab, travel, rep, cfg),
        "deep_bow": ur._deep_bow(lab, m.trunk_z, mask, rep, cfg),
        "hands_front": ur.periodic_hands_in_front(lab, ur._hands_features(m, mask, cfg), rep, cfg),
        "seated_bow": ur.seated_bow(lab, ur.box_mean(m.thighs, mask, w), rep, cfg),
    }  # fmt: skip
    motions = np.array(rep.module_motions)
    sc = np.where(np.isfinite(out["score"]), out["score"], -np.inf)
    best = np.argmax(sc, axis=1)
    other = motions[None, :] != motions[best][:, None]
    second = np.max(np.where(other, sc, -np.inf), axis=1)
    with np.errstate(invalid="ignore"):  # frames with no finite score: -inf - -inf, masked below
        margin = np.where(np.isfinite(second), sc[np.arange(t_len), best] - second, np.inf)
    k = np.clip(np.round((rec.time - res.time[0]) * cfg.rate_hz).astype(int), 0, t_len - 1)
    out["both_hands"] = two_hand_frames(m.lower, mask, cfg)
    out["source_time"] = np.asarray(rec.time)
    return out, masks, margin, k


def labels_of(core, combo, rep, cfg):
    """[F] str: the source frames' labels with the combination's rules and open-set decision."""
    out, masks, margin, k = core
    rules, (kind, value) = combo
    lab = out["label"].copy()
    for on, name in zip(rules, RULES):
        if on:
            lab[masks[name]] = sg.UNKNOWN_INDEX
    if kind != "none":
        feat = out["similarity"] if kind == "similarity" else margin
        lab[(lab >= 0) & (feat < value)] = sg.UNKNOWN_INDEX
    lab = one_hand_label(lab, out["score"], two_hand_waves(lab, out["both_hands"], rep), rep)
    lab = segments.merge_short_runs(lab, out["score"], k, out["source_time"], cfg.min_segment_s)
    names = np.array(list(rep.module_motions) + [sg.UNKNOWN, ""], dtype=object)
    return names[np.where(lab >= 0, lab, np.where(lab == sg.UNKNOWN_INDEX, len(names) - 2,
                                                   len(names) - 1))][k]


def add(counts, truth, pred):
    """counts: truth -> [ok, n] (``unknown`` rows: ok = labelled unknown)."""
    for t, p in zip(truth, pred):
        c = counts[t]
        c[1] += 1
        c[0] += int(p == sg.UNKNOWN) if t == "unknown" else int(correct(t, p or "none"))


def metrics(counts) -> dict:
    rep_ok = sum(counts[m][0] for m in EVAL if m in counts)
    rep_n = sum(counts[m][1] for m in EVAL if m in counts)
    rec = {m: counts[m][0] / counts[m][1] for m in MOTIONS if counts.get(m, (0, 0))[1]}
    unk = counts.get("unknown", (0, 0))
    out = {"frames": rep_n, "accuracy": rep_ok / rep_n if rep_n else None,
           "mean_recall": float(np.mean(list(rec.values()))) if rec else None, "recall": rec,
           "non_repertoire_frames": unk[1], "unknown_recall": unk[0] / unk[1] if unk[1] else None}
    # the objective: every repertoire row kind (wave_both too: one-hand labels count) and unknown
    parts = [counts[m][0] / counts[m][1] for m in EVAL if counts.get(m, (0, 0))[1]]
    parts += [out["unknown_recall"]] if unk[1] else []
    out["balanced"] = float(np.mean(parts)) if parts else None
    return out


def merge(parts):
    tot = defaultdict(lambda: [0, 0])
    for c in parts:
        for t, (ok, n) in c.items():
            tot[t][0] += ok
            tot[t][1] += n
    return tot


def spread(per_group: dict, key: str) -> dict:
    v = [m[key] for m in per_group.values() if m[key] is not None]
    return {"mean": float(np.mean(v)) if v else None, "std": float(np.std(v)) if v else None,
            "min": float(np.min(v)) if v else None, "max": float(np.max(v)) if v else None,
            "groups": len(v)}


def cross_validate(counts, group_of):
    """counts[combo][unit] -> truth counts; group_of[unit] -> fold group. Per held-out group:
    the combo chosen on the others, its metrics there; and the pooled held-out metrics."""
    groups = sorted(set(group_of.values()))
    held, chosen = {}, {}
    for g in groups:
        train = [u for u in group_of if group_of[u] != g]
        test = [u for u in group_of if group_of[u] == g]
        best = max(COMBOS, key=lambda c: (metrics(merge(counts[c][u] for u in train))["balanced"] or 0,
                                          c == DEFAULT))
        chosen[g] = best
        held[g] = merge(counts[best][u] for u in test)
    per = {g: metrics(c) for g, c in held.items()}
    fixed = {g: metrics(merge(counts[DEFAULT][u] for u in group_of if group_of[u] == g))
             for g in groups}
    def describe(c):
        rules, (kind, value) = c
        return {"rules": [r for on, r in zip(rules, RULES) if on], "open_set": kind, "threshold": value}
    keys = ("accuracy", "mean_recall", "unknown_recall", "balanced")
    return {
        "pooled": metrics(merge(held.values())),
        "spread": {k: spread(per, k) for k in keys},
        "fixed_pooled": metrics(merge(counts[DEFAULT][u] for u in group_of)),
        "fixed_spread": {k: spread(fixed, k) for k in keys},
        "per_group": {g: {**per[g], "chosen": describe(chosen[g]), "fixed": fixed[g]} for g in groups},
        "choices": {json.dumps(describe(c)): sum(1 for g in groups if chosen[g] == c)
                    for c in set(chosen.values())},
    }  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "mocap"))
    ap.add_argument("--json", help="write the results here (e.g. docs/bench/segmentation_lopo.json)")
    args = ap.parse_args(argv)
    data = Path(args.data)
    labels = read_labels(data)
    cfg = sg.SegmentationConfig()
    rep = sg.build_repertoire()
    counts = {c: {} for c in COMBOS}
    person, dataset = {}, {}
    t0 = time.time()
    for i, file in enumerate(sorted(labels)):
        rows = [r for r in labels[file] if r[0] in EVAL + NON_REPERTOIRE]
        path = data / file
        if not rows or not path.exists():
            continue
        rec = mocap.read(path)
        ds = dataset_of(file)
        variants = [(rec, {}, "")]
        if ds in KINECT and any(r[0] == "wave_right" for r in rows):
            variants.append((rec.mirrored(), {"wave_right": "wave_left"}, " (mirrored)"))
        for v, remap, tag in variants:
            try:
                core = core_pass(v, rep, cfg)
            except Exception as e:  # noqa: BLE001 - too short etc.: reported, left out
                print(f"{file}{tag}: {e}", file=sys.stderr)
                continue
            unit = file + tag
            person[unit], dataset[unit] = person_of(file), ds
            sels = []
            for motion, a, b in rows:
                if remap and motion not in remap:
                    continue
                truth = "unknown" if motion in NON_REPERTOIRE else remap.get(motion, motion)
                sels.append((truth, (v.source_frame >= a) & (v.source_frame <= b)))
            for c in COMBOS:
                lab = labels_of(core, c, rep, cfg)
                cnt = defaultdict(lambda: [0, 0])
                for truth, sel in sels:
                    add(cnt, [truth] * int(sel.sum()), lab[sel])
                counts[c][unit] = dict(cnt)
        print(f"[{i + 1}/{len(labels)}] {file} ({time.time() - t0:.0f} s)", file=sys.stderr)
    result = {
        "method": __doc__.split("\n\n")[2].strip(),
        "people": len(set(person.values())), "datasets": sorted(set(dataset.values())),
        "objective": "balanced recall: mean of the stand/walk/bow/wave_right/wave_left/wave_both "
                     "recalls and the unknown recall, pooled over the training people",
        "leave_one_person_out": cross_validate(counts, person),
        "leave_one_dataset_out": cross_validate(counts, dataset),
    }
    for name in ("leave_one_person_out", "leave_one_dataset_out"):
        r = result[name]
        p, f = r["pooled"], r["fixed_pooled"]
        sp = r["spread"]
        print(f"{name}: pooled held-out accuracy {p['accuracy']:.3f}, mean recall {p['mean_recall']:.3f}, "
              f"unknown recall {p['unknown_recall']:.3f}; fixed pipeline {f['accuracy']:.3f} / "
              f"{f['mean_recall']:.3f} / {f['unknown_recall']:.3f}; across groups accuracy "
              f"{sp['accuracy']['mean']:.3f} +- {sp['accuracy']['std']:.3f}, unknown recall "
              f"{sp['unknown_recall']['mean']:.3f} +- {sp['unknown_recall']['std']:.3f}; choices "
              f"{r['choices']}")
    cli_common.write_json(result, args.json, echo=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
