"""rerun visualisation (mjx_imitation.viz): the saved .rrd is read back with rerun's own reader.

No display is needed. The segmentation itself (slow to compile on CPU, and tested in
test_segmentation.py) is replaced here by the demonstrator's ground truth, packed as a
SegmentationResult, so these tests check what viz logs, not how well segmentation works.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rerun")

from mjx_imitation import demonstrator as dm  # noqa: E402
from mjx_imitation import mocap, playback, robot, skeleton, viz  # noqa: E402
from mjx_imitation import viz_geometry, viz_log, viz_recording, viz_run  # noqa: E402
from mjx_imitation import segmentation as sg  # noqa: E402
from mjx_imitation.cli import view as view_cli  # noqa: E402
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
    view_cli.add_parser(sub)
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
    """A finished run directory without training, made through rundir as the trainer makes it:
    config.yaml, the checkpoint of the final learning update (every run its own via-points) and
    metrics.json (schema 2, 3 updates, made-up numbers) whose best run per group is known."""
    from mjx_imitation import config as config_lib
    from mjx_imitation import package_data, rundir

    out = tmp_path_factory.mktemp("run") / "tiny_run"
    cfg = config_lib.load(package_data.config("quick"),
                          ["trial.walking_steps=1", "learning.num_updates=3",
                           "sweep.w_s=[0.0, 0.6, 1.0]", "sweep.runs_per_weight=2",
                           "sweep.baseline=true", "sweep.controls=[0.6]"])
    setup = rundir.Setup.of(cfg)
    state = rundir.empty_state(setup)
    R, U, F = setup.runs.count, cfg.learning.num_updates, setup.fit_updates
    rng = np.random.default_rng(0)
    for f in state["metrics"]:
        state["metrics"][f][:] = rng.uniform(0.0, 1.0, (U, R))
    state["metrics"]["fell"][:] = 0.0
    state["metrics"]["cumulative_falls"][:] = np.cumsum(rng.integers(0, 3, (U, R)), axis=0)
    state["metrics"]["e_m"][1, 0] = np.nan  # a non-finite value, written as null
    for f in state["final"]:
        state["final"][f][:] = rng.uniform(0.0, 1.0, R)
    # in every group the second run has the higher final E_M, but in group 0 it is NaN (null)
    e_m = np.tile([0.1, 0.2], R // 2).astype(np.float32)
    e_m[1] = np.nan
    state["final"]["e_m"][:] = e_m
    state["final_done"] = np.asarray(1, np.int32)
    state["theta"] += 0.002 * np.arange(R, dtype=np.float32)[:, None]
    state["step"] = np.asarray(F + U, np.int32)
    rd = rundir.RunDir(out)
    rd.write_config(cfg)
    with rd.checkpointer() as ckpt:
        ckpt.save(int(state["step"]), state)
    rd.write_metrics(rundir.build_metrics(setup, state, {}, {}))
    return out, rd.read_metrics(), setup, state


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
    from mjx_imitation import report, rollout

    path, doc, setup, state = run_dir
    out = tmp_path / "run.rrd"
    result = viz.save([path], out)
    info = result["inputs"][0]
    s = viz.summarize_rrd(out)
    root = info["entity"]
    assert root == "/tiny_run" and info["updates"] == 3 and info["final"] and not info["warnings"]
    groups = doc["groups"]
    assert groups == ["w_S=0.0", "w_S=0.6", "w_S=1.0", "control w_S=0.6", "baseline"]
    for c in report.CURVES:
        series = sorted(k for k in s if k.startswith(f"{root}/curves/{c.key}/"))
        assert series == sorted(f"{root}/curves/{c.key}/{viz.entity_part(g)}" for g in groups)
        # learning updates 0 .. U: the trial fields end with the final trial at u = U = 3
        want = [0, 1, 2] if c.key == "falls_per_trial" else [0, 1, 2, 3]
        for k in series:
            assert s[k]["timelines"] == [viz.UPDATE_TIMELINE]
            assert s[k]["times"][viz.UPDATE_TIMELINE] == want
    # the group mean of the report's curve, the final trial last
    got = [v[0] for v in read_component(out, f"{root}/curves/distance/w_S_0.6", "Scalars:scalars")]
    want = np.mean(np.array(doc["per_run"]["distance"])[[2, 3]], axis=0).tolist()
    want.append(np.mean(np.array(doc["final"]["per_run"]["distance"])[[2, 3]]))
    np.testing.assert_allclose(got, want, atol=1e-9)
    falls = [v[0] for v in read_component(out, f"{root}/curves/falls_per_trial/baseline",
                                          "Scalars:scalars")]
    cum = np.array(doc["per_run"]["cumulative_falls"])[[8, 9]]
    M = doc["config"]["learning"]["num_policies"]  # perturbed trials per update
    np.testing.assert_allclose(falls, np.mean(cum / (np.arange(1, 4) * M), axis=0), atol=1e-9)
    e_m = [v[0] for v in read_component(out, f"{root}/curves/e_m/w_S_0.0", "Scalars:scalars")]
    assert np.isfinite(e_m[1])  # run 0 null, run 1 finite: the mean over the finite one
    # best run per group: the highest final E_M (null counts as worst), as export picks
    assert report.best_runs(doc) == {"w_S=0.0": 0, "w_S=0.6": 3, "w_S=1.0": 5,
                                     "control w_S=0.6": 7, "baseline": 9}
    assert {g: b["run"] for g, b in info["best"].items()} == report.best_runs(doc)
    # each walk is the best run's final via-points, replayed by rollout.play_mujoco
    model = robot.load_model()
    r = info["best"]["w_S=0.6"]["run"]
    viaset = dataclasses.replace(setup.layout.base, angles=setup.layout.angles_of(state["theta"][r]))
    spec = rollout.RolloutSpec.from_seconds(info["walk_seconds"], robot.PhysicsConfig())
    ref = rollout.play_mujoco(model, viaset, spec)
    replayed = [v[0] for v in read_component(out, f"{root}/walks/w_S_0.6/distance", "Scalars:scalars")]
    np.testing.assert_allclose(replayed[1:], ref["distance"], atol=1e-12)
    assert info["best"]["w_S=0.6"]["final_trial"]["e_m"] == doc["final"]["per_run"]["e_m"][r]
    steps = int(round(info["walk_seconds"] / robot.PhysicsConfig().control_dt))
    for g in groups:
        base = f"{root}/walks/{viz.entity_part(g)}"
        for b in range(1, model.nbody):
            e = s[f"{base}/robot/bodies/{model.body(b).name}"]
            # walking on sim_time, standing (limbs in place) at update 0
            assert e["rows"] == steps + 2
            assert e["timelines"] == [viz.SIM_TIMELINE, viz.UPDATE_TIMELINE]
            assert e["times"][viz.UPDATE_TIMELINE] == [0]
        assert s[f"{base}/distance"]["rows"] == steps + 1
        assert s[f"{base}/info"]["rows"] == 1
        assert s[f"{base}/robot"]["static"]
        assert sum(k.startswith(f"{base}/robot/bodies/") and "Boxes3D:half_sizes"
                   in v["components"] for k, v in s.items()) == 8


def test_run_blueprint_opens_on_the_learning_curves(tmp_path, run_dir):
    from rerun.chunk import RrdReader

    path, *_ = run_dir
    out = tmp_path / "bp.rrd"
    viz.save([path], out, robot=False)
    reader = RrdReader(str(out))
    (blueprint,) = reader.blueprints()
    timelines = []
    for chunk in reader.stream(store=blueprint).to_chunks():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.endswith("TimePanelBlueprint:timeline"):
                timelines += [v for v in batch.column(name).to_pylist() if v is not None]
    assert [t if isinstance(t, str) else t[0] for t in timelines] == [viz.UPDATE_TIMELINE]


def test_run_without_checkpoint_logs_curves_only(tmp_path, run_dir):
    from mjx_imitation import rundir

    path, doc, *_ = run_dir
    bare = tmp_path / "bare"
    bare.mkdir()
    rundir.RunDir(bare).write_metrics(doc)
    result = viz.save([bare], tmp_path / "bare.rrd")
    s = viz.summarize_rrd(tmp_path / "bare.rrd")
    assert sum(k.startswith("/bare/curves/") for k in s) == 4 * len(doc["groups"])
    assert not any(k.startswith("/bare/walks/") for k in s)
    assert result["inputs"][0]["warnings"][0].startswith("best walks not shown:")


def test_bad_metrics_json(tmp_path, run_dir):
    from mjx_imitation.rundir import RunDirError

    d = tmp_path / "broken"
    d.mkdir()
    (d / "metrics.json").write_text("{not json")
    with pytest.raises(RunDirError, match="not valid JSON"):
        viz.save([d], tmp_path / "x.rrd")
    doc = dict(run_dir[1], schema_version=1)  # a metrics.json of the old schema
    (d / "metrics.json").write_text(json.dumps(doc))
    with pytest.raises(RunDirError, match="schema_version 1"):
        viz.save([d], tmp_path / "x.rrd")
    assert not (tmp_path / "x.rrd").exists()


# ---------------------------------------------------------------------------------- CLI


def test_view_help(capsys):
    with pytest.raises(SystemExit) as exc:
        view_parser().parse_args(["view", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "--save" in text and "--spawn" in text and "--robot-scale" in text


def test_view_cli_saves(tmp_path, demo_file, demo_seg, monkeypatch, capsys):
    monkeypatch.setattr(viz_recording, "_segment", lambda recording, repertoire=None: demo_seg)
    monkeypatch.setattr(sg, "build_repertoire", lambda *a, **k: None)
    out = tmp_path / "cli.rrd"
    args = view_parser().parse_args(["view", str(demo_file), "--save", str(out), "--no-robot",
                                     "--quiet"])
    assert args.func is view_cli.run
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
        pytest.skip("the view subcommand is not wired into the cli yet")
    assert cli.main(["view", str(demo_file)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "--save" in err[0]


# ---------------------------------------------------------------------------------- imports


def test_rerun_imported_only_inside_functions():
    for module in (viz, viz_geometry, viz_log, viz_recording, viz_run):
        tree = ast.parse(Path(module.__file__).read_text())
        for node in tree.body:  # module level only
            if isinstance(node, ast.Import):
                assert not any(a.name.split(".")[0] == "rerun" for a in node.names)
            if isinstance(node, ast.ImportFrom):
                assert (node.module or "").split(".")[0] != "rerun"


def test_missing_rerun_is_a_user_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)
    with pytest.raises(ConfigError, match="rerun-sdk"):
        viz.open_stream("x.rrd")
