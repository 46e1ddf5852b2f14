"""rerun visualisation (mjx_imitation.viz): the saved .rrd is read back with rerun's own reader.

No display is needed. The segmentation itself (slow to compile on CPU, and tested in
test_segmentation.py) is replaced here by the demonstrator's ground truth, packed as a
SegmentationResult, so these tests check what viz logs, not how well segmentation works.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rerun")

from mjx_imitation import demonstrator as dm  # noqa: E402
from mjx_imitation import mocap, playback, robot, skeleton, viz  # noqa: E402
from mjx_imitation import segmentation as sg  # noqa: E402
from mjx_imitation.errors import ConfigError, InputFileError, MjxImitationError  # noqa: E402

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SCRIPT = [dm.Segment("stand", 1.5), dm.Segment("walk", 2.0, period=1.1),
          dm.Segment("wave_right", 1.5, period=0.7)]


# ---------------------------------------------------------------------------------- helpers


def truth_segmentation(recording, labels_doc) -> sg.SegmentationResult:
    """The demonstrator's ground truth as a SegmentationResult of the recording's frames."""
    names = tuple(playback.REPERTOIRE)
    fr = labels_doc["frames"]
    k = np.clip(np.searchsorted(fr["time"], recording.time - 1e-9), 0, len(fr["time"]) - 1)
    label = np.array([str(x) for x in fr["label"][k]], dtype=object)
    idx = np.array([names.index(x) for x in label])
    scores = np.full((len(label), len(names)), 0.3)
    scores[np.arange(len(label)), idx] = 0.9
    segs = []
    for a, b in viz._runs_of(list(label)):
        per = np.nanmean(fr["period"][k[a:b]]) if label[a] in dm.PERIODIC_MOTIONS else None
        segs.append(sg.Segment(motion=label[a], start=float(recording.time[a]),
                               end=float(recording.time[b - 1]), similarity=0.9,
                               period=None if per is None else float(per),
                               phase=None if per is None else float(fr["phase"][k[a]])))
    return sg.SegmentationResult(
        path=recording.path, repertoire=names, time=np.asarray(recording.time),
        source_frame=np.asarray(recording.source_frame), label=label,
        similarity=scores[np.arange(len(label)), idx], scores=scores,
        period=fr["period"][k], phase=fr["phase"][k], segments=tuple(segs), analysis={},
    )


def read_component(rrd, entity: str, component: str) -> list:
    """All values of one component of one entity, read with rerun.chunk.RrdReader."""
    from rerun.chunk import RrdReader

    out = []
    for chunk in RrdReader(str(rrd)).stream().to_chunks():
        if chunk.entity_path == entity:
            batch = chunk.to_record_batch()
            if component in batch.schema.names:
                out.extend(batch.column(component).to_pylist())
    return out


def view_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mjx-imitation")
    sub = parser.add_subparsers(dest="command", required=True)
    viz.add_parser(sub)
    return parser


# ---------------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    path, _ = dm.write(tmp_path_factory.mktemp("viz") / "demo.csv", dm.demonstrate(SCRIPT, seed=3))
    return path


@pytest.fixture(scope="module")
def demo_seg(demo_file):
    return truth_segmentation(mocap.read(demo_file), dm.read_labels(demo_file))


@pytest.fixture(scope="module")
def recording_rrd(tmp_path_factory, demo_file, demo_seg):
    out = tmp_path_factory.mktemp("viz_rrd") / "rec.rrd"
    result = viz.save([demo_file], out, segmentation=demo_seg)
    return out, result, viz.summarize_rrd(out)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A run directory without training: config.yaml, a checkpoint of the initial state, and a
    synthetic metrics.json (3 updates) whose best run per group is known."""
    from mjx_imitation import config as config_lib
    from mjx_imitation import train

    out = tmp_path_factory.mktemp("run") / "tiny_run"
    out.mkdir()
    cfg = config_lib.load(PROJECT_ROOT / "configs" / "quick.yaml",
                          ["trial.walking_steps=1", "learning.num_updates=3",
                           "sweep.w_s=[0.0, 0.6, 1.0]", "sweep.runs_per_weight=2",
                           "sweep.baseline=true"])
    (out / "config.yaml").write_text(config_lib.dump(cfg))
    _, layout, runs, _ = _layout_runs(cfg)
    state = train.empty_state(cfg, runs, layout)
    state["step"] = np.asarray(3 + cfg.sweep.baseline_fit_updates, np.int32)
    ckpt = train.Checkpointer(out / "checkpoints")
    ckpt.save(int(state["step"]), state)
    ckpt.close()
    R, U = runs.count, 3
    rng = np.random.default_rng(0)
    per_run = {f: rng.uniform(0.0, 1.0, (R, U)).round(4).tolist() for f in train.METRIC_FIELDS}
    per_run["fell"] = np.zeros((R, U)).tolist()
    dist = np.array(per_run["distance"])
    # in every group the second run walks further at the last update, but in group 0 it fell
    for g in range(len(runs.groups())):
        a, b = 2 * g, 2 * g + 1
        dist[a, -1], dist[b, -1] = 0.1, 0.2
    per_run["distance"] = dist.tolist()
    per_run["fell"][1][-1] = 1.0
    per_run["cumulative_falls"] = np.cumsum(np.array(per_run["fell"]), axis=1).tolist()
    per_run["e_m"][0][1] = None  # a non-finite value written as null
    doc = {
        "completed_updates": U, "num_updates": U,
        "runs": [{"index": i, "group": runs.labels[i], "w_s": float(runs.w_s[i]),
                  "seed": int(runs.seed[i]), "baseline": bool(runs.baseline[i])} for i in range(R)],
        "groups": runs.groups(), "fields": list(train.METRIC_FIELDS), "per_run": per_run,
    }
    (out / "metrics.json").write_text(json.dumps(doc))
    return out, doc


def _layout_runs(cfg):
    from mjx_imitation import sweep, train

    model = robot.load_model(cfg.physics)
    walk = playback.load_motion(cfg.motion, model)
    layout = sweep.ParameterLayout.of(walk, model, playback.listed_joints(cfg.motion),
                                      cfg.learning.joints, cfg.learning.viapoints)
    return model, layout, sweep.Runs.of(cfg), walk


# ---------------------------------------------------------------------------------- recording


def test_recording_skeleton_one_time_point_per_frame(recording_rrd, demo_file):
    out, result, s = recording_rrd
    rec = mocap.read(demo_file)
    root = result["inputs"][0]["entity"]
    assert root == "/demo"
    joints, links = s[f"{root}/human/joints"], s[f"{root}/human/links"]
    for e in (joints, links):
        assert e["timelines"] == [viz.RECORDING_TIMELINE]
        assert e["rows"] == len(rec.time)
        assert len(e["times"][viz.RECORDING_TIMELINE]) == len(rec.time)
        np.testing.assert_allclose(e["times"][viz.RECORDING_TIMELINE], rec.time, atol=1e-6)
    assert set(joints["instances"]["Points3D:positions"]) == {skeleton.NUM_JOINTS}
    assert set(links["instances"]["LineStrips3D:strips"]) == {skeleton.NUM_LINKS}  # 11 strips
    # every strip joins the two joints of its link, at the recording's positions
    strips = read_component(out, f"{root}/human/links", "LineStrips3D:strips")
    first = np.array(strips[0], dtype=float)  # [11, 2, 3] at frame 0
    np.testing.assert_allclose(first[:, 0], rec.joints[0, list(skeleton.LINK_FROM)], atol=1e-5)
    np.testing.assert_allclose(first[:, 1], rec.joints[0, list(skeleton.LINK_TO)], atol=1e-5)


def test_recording_segmentation_series(recording_rrd, demo_seg):
    _, result, s = recording_rrd
    root = result["inputs"][0]["entity"]
    frames = len(demo_seg.time)
    sim = sorted(k for k in s if k.startswith(f"{root}/segmentation/similarity/"))
    assert sim == sorted(f"{root}/segmentation/similarity/{m}" for m in demo_seg.repertoire)
    for key in sim + [f"{root}/segmentation/{n}" for n in ("period", "phase", "label_similarity")]:
        assert s[key]["rows"] == frames, key
        assert "Scalars:scalars" in s[key]["components"]
    label = s[f"{root}/segmentation/label"]
    assert label["rows"] == len(demo_seg.segments) == 3  # one state change per segment
    assert "StateChange:state" in label["components"]
    assert s[f"{root}/segmentation/segments"]["rows"] == 3
    assert [x for x in read_component(recording_rrd[0], f"{root}/segmentation/label",
                                      "StateChange:state") if x is not None] == [
        ["stand"], ["walk"], ["wave_right"]]
    # the demonstrator's ground truth is shown too
    assert s[f"{root}/truth/label"]["rows"] == 3
    assert s[f"{root}/truth/period"]["rows"] == frames
    assert result["inputs"][0]["segments"][1]["motion"] == "walk"
    assert s["__blueprints__"]["count"] == 1


def test_recording_robot_geometry_and_poses(recording_rrd, demo_seg):
    out, result, s = recording_rrd
    root = result["inputs"][0]["entity"]
    model = robot.load_model()
    geoms = viz.robot_geometry(model)
    kinds = {g["kind"] for g in geoms}
    assert {"box", "capsule", "sphere"} <= kinds
    archetype = {"box": "Boxes3D:half_sizes", "capsule": "Capsules3D:lengths",
                 "sphere": "Ellipsoids3D:half_sizes"}
    for kind, comp in archetype.items():
        logged = [k for k, v in s.items() if k.startswith(f"{root}/robot/bodies/")
                  and comp in v["components"]]
        assert len(logged) == sum(g["kind"] == kind for g in geoms), kind
    # a capsule's ends are the MJCF fromto (left_upper_arm: 0 0.008 0 -> 0 0.008 -0.055)
    ent = f"{root}/robot/bodies/left_upper_arm/left_upper_arm"
    start = np.array(read_component(out, ent, "Capsules3D:translations")[0][0])
    length = read_component(out, ent, "Capsules3D:lengths")[0][0]
    qx, qy, qz, qw = read_component(out, ent, "Capsules3D:quaternions")[0][0]
    axis = viz._quat_rotate([qw, qx, qy, qz], [0.0, 0.0, length])
    ends = sorted([tuple(start.round(6)), tuple((start + axis).round(6))], key=lambda p: -p[2])
    np.testing.assert_allclose(ends, [(0, 0.008, 0), (0, 0.008, -0.055)], atol=1e-6)
    # the sphere head keeps its radius, the boxes their half sizes
    head = read_component(out, f"{root}/robot/bodies/head/head", "Ellipsoids3D:half_sizes")[0][0]
    np.testing.assert_allclose(head, [0.027] * 3, atol=1e-7)
    sole = read_component(out, f"{root}/robot/bodies/left_foot/left_sole", "Boxes3D:half_sizes")
    np.testing.assert_allclose(sole[0][0], [0.045, 0.026, 0.0035], atol=1e-7)
    # every body has one pose per control step of the played segments, on the file's clock
    bodies = [model.body(b).name for b in range(1, model.nbody)]
    rows = {s[f"{root}/robot/bodies/{b}"]["rows"] for b in bodies}
    assert len(rows) == 1 and rows.pop() > 0.9 * (demo_seg.time[-1] - demo_seg.time[0]) * 50
    torso = s[f"{root}/robot/bodies/torso"]
    assert torso["timelines"] == [viz.RECORDING_TIMELINE]
    assert torso["times"][viz.RECORDING_TIMELINE][0] == pytest.approx(demo_seg.time[0])
    # the robot placement: one transform per segment, with the documented scale
    place = s[f"{root}/robot"]
    assert place["rows"] == len(demo_seg.segments)
    scale = read_component(out, f"{root}/robot", "Transform3D:scale")
    np.testing.assert_allclose(np.array(scale).reshape(-1, 3), viz.DEFAULT_RECORDING_ROBOT_SCALE)
    assert result["inputs"][0]["robot_scale"] == viz.DEFAULT_RECORDING_ROBOT_SCALE
    sites = s[f"{root}/robot/skeleton/links"]
    assert set(sites["instances"]["LineStrips3D:strips"]) == {skeleton.NUM_LINKS}


def test_simulate_poses_matches_play_mujoco():
    from mjx_imitation import rollout

    physics = robot.PhysicsConfig()
    model = robot.load_model(physics)
    viaset = playback.load_motion("walk", model)
    sim = viz.simulate_poses(model, viaset, 0.4, physics)
    ref = rollout.play_mujoco(model, viaset, rollout.RolloutSpec.from_seconds(0.4, physics))
    torso = model.body("torso").id
    assert sim["xpos"].shape == (21, model.nbody, 3)
    np.testing.assert_allclose(sim["xpos"][1:, torso], ref["base_pos"], atol=1e-9)
    np.testing.assert_allclose(sim["distance"][1:], ref["distance"], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(sim["xquat"], axis=-1)[:, 1:], 1.0, atol=1e-9)


# ---------------------------------------------------------------------------------- training run


def test_run_learning_curves_and_best_walks(tmp_path, run_dir):
    path, doc = run_dir
    out = tmp_path / "run.rrd"
    result = viz.save([path], out)
    info = result["inputs"][0]
    s = viz.summarize_rrd(out)
    root = info["entity"]
    assert root == "/tiny_run"
    groups = doc["groups"]
    assert groups == ["w_S=0.0", "w_S=0.6", "w_S=1.0", "baseline"]
    for metric in viz.CURVE_METRICS:
        series = sorted(k for k in s if k.startswith(f"{root}/curves/{metric}/"))
        assert series == sorted(f"{root}/curves/{metric}/{viz.entity_part(g)}" for g in groups)
        for k in series:
            assert s[k]["rows"] == 3
            assert s[k]["timelines"] == [viz.UPDATE_TIMELINE]
            assert s[k]["times"][viz.UPDATE_TIMELINE] == [1, 2, 3]
    # the group mean, with a null (NaN) kept as a gap value
    got = [v[0] for v in read_component(out, f"{root}/curves/distance/w_S_0.6", "Scalars:scalars")]
    want = np.mean(np.array(doc["per_run"]["distance"])[[2, 3]], axis=0)
    np.testing.assert_allclose(got, want, atol=1e-9)
    e_m = [v[0] for v in read_component(out, f"{root}/curves/e_m/w_S_0.0", "Scalars:scalars")]
    assert np.isfinite(e_m[1])  # run 0 null, run 1 finite: the mean over the finite one
    # best run per group: furthest without falling at the last update
    assert viz.best_runs(doc) == {"w_S=0.0": 0, "w_S=0.6": 3, "w_S=1.0": 5, "baseline": 7}
    assert {g: b["run"] for g, b in info["best"].items()} == viz.best_runs(doc)
    model = robot.load_model()
    steps = int(round(info["walk_seconds"] / robot.PhysicsConfig().control_dt))
    for g in groups:
        base = f"{root}/walks/{viz.entity_part(g)}"
        for b in range(1, model.nbody):
            e = s[f"{base}/robot/bodies/{model.body(b).name}"]
            assert e["rows"] == steps + 1 and e["timelines"] == [viz.SIM_TIMELINE]
        assert s[f"{base}/distance"]["rows"] == steps + 1
        assert s[f"{base}/info"]["rows"] == 1
        assert s[f"{base}/robot"]["static"]
        assert sum(k.startswith(f"{base}/robot/bodies/") and "Boxes3D:half_sizes"
                   in v["components"] for k, v in s.items()) == 8


def test_run_without_checkpoint_logs_curves_only(tmp_path, run_dir):
    path, doc = run_dir
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "metrics.json").write_text(json.dumps(doc))
    result = viz.save([bare], tmp_path / "bare.rrd")
    s = viz.summarize_rrd(tmp_path / "bare.rrd")
    assert sum(k.startswith("/bare/curves/") for k in s) == 4 * len(doc["groups"])
    assert not any(k.startswith("/bare/walks/") for k in s)
    assert result["inputs"][0]["warnings"]


def test_bad_metrics_json(tmp_path):
    d = tmp_path / "broken"
    d.mkdir()
    (d / "metrics.json").write_text("{not json")
    with pytest.raises(InputFileError, match="not valid JSON"):
        viz.save([d], tmp_path / "x.rrd")
    (d / "metrics.json").write_text(json.dumps({"groups": [], "runs": []}))
    with pytest.raises(InputFileError, match="per_run"):
        viz.save([d], tmp_path / "x.rrd")


# ---------------------------------------------------------------------------------- CLI


def test_view_help(capsys):
    with pytest.raises(SystemExit) as exc:
        view_parser().parse_args(["view", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "--save" in text and "--spawn" in text and "--robot-scale" in text


def test_view_cli_saves(tmp_path, demo_file, demo_seg, monkeypatch, capsys):
    monkeypatch.setattr(viz, "_segment", lambda recording, repertoire=None: demo_seg)
    monkeypatch.setattr(sg, "build_repertoire", lambda *a, **k: None)
    out = tmp_path / "cli.rrd"
    args = view_parser().parse_args(["view", str(demo_file), "--save", str(out), "--no-robot",
                                     "--quiet"])
    assert args.func is viz.cmd_view
    assert args.func(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["rrd"] == str(out) and doc["spawned"] is False
    assert doc["inputs"][0]["entity"] == "/demo" and doc["inputs"][0]["robot_scale"] is None
    s = viz.summarize_rrd(out)
    assert s["/demo/human/joints"]["rows"] == len(demo_seg.time)
    assert len([k for k in s if k.startswith("/demo/segmentation/similarity/")]) == 5
    assert not any(k.startswith("/demo/robot") for k in s)


@pytest.mark.parametrize("argv, error, match", [
    (["{file}"], ConfigError, "--save"),
    (["{file}", "--save", "{tmp}/x.txt"], ConfigError, r"\.rrd"),
    (["{tmp}/missing.csv", "--save", "{tmp}/x.rrd"], InputFileError, "no such file"),
    (["{tmp}", "--save", "{tmp}/x.rrd"], InputFileError, "not a training run directory"),
    (["{file}", "--save", "{tmp}/x.rrd", "--robot-scale", "0"], ConfigError, "robot-scale"),
    (["{file}", "--spawn"], ConfigError, "display"),
])
def test_view_user_errors(tmp_path, demo_file, monkeypatch, argv, error, match):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    argv = [a.format(file=demo_file, tmp=tmp_path) for a in argv]
    args = view_parser().parse_args(["view", *argv])
    with pytest.raises(error, match=match) as exc:
        args.func(args)
    assert isinstance(exc.value, MjxImitationError)
    assert not (tmp_path / "x.rrd").exists()


def test_view_through_cli_main_if_wired(tmp_path, demo_file, capsys):
    from mjx_imitation import cli

    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    if "view" not in sub.choices:
        pytest.skip("the view subcommand is not wired into cli.py yet")
    assert cli.main(["view", str(demo_file)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "--save" in err[0]


# ---------------------------------------------------------------------------------- imports


def test_rerun_imported_only_inside_functions():
    tree = ast.parse(Path(viz.__file__).read_text())
    for node in tree.body:  # module level only
        if isinstance(node, ast.Import):
            assert not any(a.name.split(".")[0] == "rerun" for a in node.names)
        if isinstance(node, ast.ImportFrom):
            assert (node.module or "").split(".")[0] != "rerun"


def test_missing_rerun_is_a_user_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)
    with pytest.raises(ConfigError, match="rerun-sdk"):
        viz.open_stream("x.rrd")
