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

from mjx_imitation.cli import _signals
from mjx_imitation import demonstrator as dm  # noqa: E402
from mjx_imitation import engine_mujoco, mocap, playback, robot, skeleton, viz  # noqa: E402
from mjx_imitation.viz import blueprint as viz_blueprint  # noqa: E402
from mjx_imitation.viz import geometry as viz_geometry  # noqa: E402
from mjx_imitation.viz import live as viz_live  # noqa: E402
from mjx_imitation.viz import log as viz_log  # noqa: E402
from mjx_imitation.viz import recording_view as viz_recording  # noqa: E402
from mjx_imitation.viz import run_view as viz_run  # noqa: E402
from mjx_imitation.viz import sinks as viz_sinks  # noqa: E402
from mjx_imitation import segmentation as sg  # noqa: E402
from mjx_imitation.cli import view as view_cli  # noqa: E402
from mjx_imitation.errors import ConfigError, InputFileError, MjxImitationError  # noqa: E402

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SCRIPT = [dm.Segment("stand", 1.5), dm.Segment("walk", 2.0, period=1.1),
          dm.Segment("wave_right", 1.5, period=0.7)]


# ---------------------------------------------------------------------------------- helpers


def truth_segmentation(recording, labels_doc) -> sg.SegmentationResult:
    """The demonstrator's ground truth as a SegmentationResult of the recording's frames."""
    names = tuple(playback.motion_names())
    fr = labels_doc["frames"]
    k = np.clip(np.searchsorted(fr["time"], recording.time - 1e-9), 0, len(fr["time"]) - 1)
    label = np.array([str(x) for x in fr["label"][k]], dtype=object)
    idx = np.array([names.index(x) for x in label])
    scores = np.full((len(label), len(names)), 0.3)
    scores[np.arange(len(label)), idx] = 0.9
    segs = []
    for a, b in viz._runs_of(list(label)):
        per = np.nanmean(fr["period"][k[a:b]]) if label[a] in dm.periodic_motions() else None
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
    ref = engine_mujoco.play_mujoco(model, viaset, rollout.RolloutSpec.from_seconds(0.4, physics))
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
    # each walk is the best run's final via-points, replayed by engine_mujoco.play_mujoco
    model = robot.load_model()
    r = info["best"]["w_S=0.6"]["run"]
    viaset = dataclasses.replace(setup.layout.base, angles=setup.layout.angles_of(state["theta"][r]))
    spec = rollout.RolloutSpec.from_seconds(info["walk_seconds"], robot.PhysicsConfig())
    ref = engine_mujoco.play_mujoco(model, viaset, spec)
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
    path, *_ = run_dir
    out = tmp_path / "bp.rrd"
    viz.save([path], out, robot=False)
    assert _blueprint_timelines(out) == [viz.UPDATE_TIMELINE]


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
    assert all(f in text for f in ("--save", "--connect", "--serve", "--spawn", "--robot-scale"))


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
    for module in (viz, viz_geometry, viz_log, viz_sinks, viz_recording, viz_run, viz_blueprint,
                   viz_live):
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


# ---------------------------------------------------------------------------------- sinks

RERUN_BIN = Path(sys.executable).with_name("rerun")


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for(predicate, timeout_s: float, what: str):
    import time

    end = time.monotonic() + timeout_s
    while True:
        try:
            value = predicate()
        except Exception:  # a file rerun is still writing
            value = None
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.2)


def _rows(rrd, entity: str) -> int:
    import warnings

    with warnings.catch_warnings():  # rerun --save writes no footer until it stops
        warnings.simplefilter("ignore")
        return viz.summarize_rrd(rrd).get(entity, {}).get("rows", 0)


@pytest.fixture
def grpc_receiver(tmp_path):
    """A headless rerun gRPC server that saves what it receives (``rerun --port P --save FILE``):
    start(pull_from=None) -> (its URL, the received .rrd). With ``pull_from`` it connects to that
    served URL and saves what it is sent from there."""
    import socket
    import subprocess

    if not RERUN_BIN.exists():
        pytest.skip("no rerun executable beside this python")
    procs = []

    def start(pull_from=None):
        port, out = _free_port(), tmp_path / f"received{len(procs)}.rrd"
        cmd = [str(RERUN_BIN), "--port", str(port), "--save", str(out)] + ([pull_from] if pull_from else [])
        procs.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))

        def listening():
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                return True

        _wait_for(listening, 30, "the rerun server to listen")
        return f"rerun+http://127.0.0.1:{port}/proxy", out

    yield start
    for p in procs:
        p.terminate()
        p.wait(10)


@pytest.mark.parametrize("text, url", [
    (None, "rerun+http://127.0.0.1:9876/proxy"),
    ("", "rerun+http://127.0.0.1:9876/proxy"),
    ("9000", "rerun+http://127.0.0.1:9000/proxy"),
    ("viewer.lan:9877", "rerun+http://viewer.lan:9877/proxy"),
    ("rerun+https://example.org:443/proxy", "rerun+https://example.org:443/proxy"),
    ("rerun://example.org/proxy", "rerun://example.org/proxy"),
])
def test_connect_url_forms(text, url):
    assert viz.connect_url(text) == url


@pytest.mark.parametrize("text", ["foo", "http://127.0.0.1:9876/proxy", "rerun+http://h:1/other",
                                  "h:port", "runs/a", "rerun+http://h:99999/proxy", ":9876"])
def test_connect_url_refuses_what_is_not_an_address(text):
    with pytest.raises(ConfigError) as exc:
        viz.connect_url(text)
    assert str(exc.value) == ("view: --connect expects PORT, HOST:PORT or "
                              f"rerun+http://HOST:PORT/proxy, got {text!r}")


def test_sink_errors_are_one_line(tmp_path, monkeypatch):
    monkeypatch.setenv("DISPLAY", ":0")
    with pytest.raises(ConfigError) as exc:
        viz.check_sinks(spawn=True, connect="")
    assert str(exc.value) == (
        "view: --spawn already streams to the spawned viewer at rerun+http://127.0.0.1:9876/proxy; "
        "give --connect another viewer's address or drop one of them")
    port = _free_port()  # closed again: nothing listens there
    with pytest.raises(ConfigError) as exc:
        viz.check_sinks(connect=str(port))
    assert str(exc.value) == (f"view: --connect rerun+http://127.0.0.1:{port}/proxy: no rerun viewer "
                              "there (Connection refused); start one with `rerun` (or give its address)")
    with pytest.raises(ConfigError) as exc:  # train names its options --rerun KIND
        viz.check_sinks(command="train", flag=lambda k: f"--rerun {k}")
    assert str(exc.value) == ("train: give --rerun save FILE.rrd, --rerun connect [ADDR], --rerun serve "
                              "or --rerun spawn (where the recording goes)")
    # several sinks at once are fine, unprobed
    s = viz.check_sinks(tmp_path / "a.rrd", False, "9000", True, probe=False)
    assert s == viz.Sinks(tmp_path / "a.rrd", False, "rerun+http://127.0.0.1:9000/proxy", True)


def test_view_connect_and_save_at_once(tmp_path, demo_file, demo_seg, monkeypatch, capsys,
                                       grpc_receiver):
    """--connect PORT streams to a running (headless) rerun server while --save writes the file:
    both get the same recording."""
    monkeypatch.setattr(viz_recording, "_segment", lambda recording, repertoire=None: demo_seg)
    monkeypatch.setattr(sg, "build_repertoire", lambda *a, **k: None)
    url, received = grpc_receiver()
    port = url.rsplit(":", 1)[1].split("/")[0]
    out = tmp_path / "both.rrd"
    args = view_parser().parse_args(["view", str(demo_file), "--save", str(out), "--connect", port,
                                     "--no-robot", "--quiet"])
    assert args.func(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["connected"] == url and doc["rrd"] == str(out) and doc["served"] is None
    saved = viz.summarize_rrd(out)
    n = len(demo_seg.time)
    assert saved["/demo/human/joints"]["rows"] == n
    _wait_for(lambda: _rows(received, "/demo/human/joints") == n, 30, "the streamed frames")
    for entity, e in saved.items():
        if entity.startswith("/demo"):
            assert _rows(received, entity) == e["rows"], entity


def test_save_serve_holds_then_keeps_the_rrd(tmp_path, demo_file, demo_seg):
    """viz.save(serve=True) calls hold(served) once everything is logged (the CLI's waits for
    Ctrl-C); the server's URL is there while it holds, and the .rrd is complete after it."""
    seen = []

    def hold(served):
        import socket
        from urllib.parse import urlsplit

        seen.append(served)
        u = urlsplit(served["grpc"])
        with socket.create_connection((u.hostname, u.port), timeout=2):
            pass  # the gRPC server listens while held

    out = tmp_path / "served.rrd"
    result = viz.save([demo_file], out, serve=True, hold=hold, segmentation=False)
    assert len(seen) == 1 and result["served"] == seen[0]
    assert seen[0]["grpc"].startswith("rerun+http://127.0.0.1:") and seen[0]["grpc"].endswith("/proxy")
    assert viz.summarize_rrd(out)["/demo/human/joints"]["rows"] == len(demo_seg.time)
    assert not list(tmp_path.glob(".*partial*"))


def test_hold_until_interrupted_says_where_and_returns_on_ctrl_c():
    import signal

    lines, naps = [], []

    def sleep(s):
        naps.append(s)
        if len(naps) == 3:
            raise KeyboardInterrupt

    before = signal.getsignal(signal.SIGTERM)
    served = {"grpc": "rerun+http://127.0.0.1:9876/proxy", "web": "http://127.0.0.1:9090/?url=x"}
    _signals.hold_until_interrupted(served, lines.append, sleep=sleep)
    assert lines == ["serving the recording at rerun+http://127.0.0.1:9876/proxy: watch it with "
                     "`rerun --connect rerun+http://127.0.0.1:9876/proxy` or in a browser at "
                     "http://127.0.0.1:9090/?url=x; Ctrl-C to stop"]
    assert len(naps) == 3 and signal.getsignal(signal.SIGTERM) is before


def test_hold_stops_on_ctrl_c_even_where_sigint_was_ignored_and_blocked():
    """A process started with SIGINT ignored and blocked (inherited from its parent) still stops
    holding on Ctrl-C; the disposition and the mask are put back afterwards."""
    import os
    import signal

    before_handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    before_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    naps = []

    def sleep(s):
        naps.append(s)
        if len(naps) == 1:
            os.kill(os.getpid(), signal.SIGINT)
        if len(naps) > 20:
            raise AssertionError("Ctrl-C did not reach the hold")

    try:
        _signals.hold_until_interrupted({"grpc": "rerun+http://127.0.0.1:1/proxy"}, lambda line: None,
                                   sleep=sleep)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        assert signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, set())
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before_mask)
        signal.signal(signal.SIGINT, before_handler)
    assert len(naps) <= 2


def _stacks_of(proc, lines) -> str:
    """A hung subprocess's stacks: native ones by gdb where it is installed, then every Python
    thread's (faulthandler on SIGABRT, PYTHONFAULTHANDLER=1), read from its stderr lines."""
    import shutil
    import signal
    import subprocess
    import time

    out = []
    if shutil.which("gdb"):
        out.append(subprocess.run(["gdb", "-p", str(proc.pid), "-batch", "-ex", "thread apply all bt"],
                                  capture_output=True, text=True, timeout=120).stdout[-20000:])
    proc.send_signal(signal.SIGABRT)
    time.sleep(3)
    while not lines.empty():
        out.append(lines.get())
    return "".join(out)[-40000:]


def test_view_serve_runs_until_ctrl_c(tmp_path, demo_file, grpc_receiver):
    """`view FILE --serve --save OUT` in a subprocess: it says its URL on stderr, a viewer that
    connects there gets the recording, and Ctrl-C ends it with exit code 0 and a complete .rrd."""
    import os
    import queue
    import re
    import signal
    import subprocess
    import threading

    out = tmp_path / "served.rrd"
    # PYTHONFAULTHANDLER: a hang is reported with every thread's Python stack (SIGABRT below)
    env = dict(os.environ, PYTHONPATH=str(PROJECT_ROOT), JAX_PLATFORMS="cpu", PYTHONFAULTHANDLER="1")
    proc = subprocess.Popen([sys.executable, "-m", "mjx_imitation", "view", str(demo_file), "--serve",
                             "--save", str(out), "--no-segmentation", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stderr], daemon=True).start()
    stdout_chunks: list = []  # read as it comes, so a full pipe cannot block the child
    reader = threading.Thread(target=lambda: stdout_chunks.append(proc.stdout.read()), daemon=True)
    reader.start()
    try:
        seen = []

        def url():
            while not lines.empty():
                seen.append(lines.get())
            m = next((re.search(r"serving the recording at (rerun\+http://\S+/proxy)", x)
                      for x in seen if "serving the recording at" in x), None)
            return m and m.group(1)

        grpc = _wait_for(url, 120, "the served URL on stderr")
        assert any(x.rstrip().endswith("; Ctrl-C to stop") for x in seen), seen
        _, received = grpc_receiver(pull_from=grpc)
        n = len(mocap.read(demo_file).time)
        _wait_for(lambda: _rows(received, "/demo/human/joints") == n, 60, "the served frames")
        assert proc.poll() is None  # still serving
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=60)
            reader.join(timeout=30)
            stdout = "".join(stdout_chunks)
        except subprocess.TimeoutExpired:
            pytest.fail("view --serve did not end within 60 s of Ctrl-C; its stacks:\n"
                        + _stacks_of(proc, lines))
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0
    doc = json.loads(stdout)
    assert doc["served"]["grpc"] == grpc and doc["rrd"] == str(out)
    assert viz.summarize_rrd(out)["/demo/human/joints"]["rows"] == n


# ---------------------------------------------------------------------------------- live training


@pytest.mark.parametrize("resumed_after", [0, 2])
def test_live_run_logs_what_view_shows(tmp_path, run_dir, resumed_after):
    """A LiveRun fed train's progress dicts update by update (from the start, or resumed after 2
    updates: those come from metrics.json), then finish(): the same entities, rows, times and
    curve values as `view DIR` of the finished run, and its blueprint opens on `update`."""
    import shutil
    from mjx_imitation import rundir

    path, doc, setup, state = run_dir
    live_dir = tmp_path / "live" / path.name  # the same name: the same entity prefix
    shutil.copytree(path, live_dir)
    (live_dir / "metrics.json").unlink()
    if resumed_after:
        partial = json.loads((path / "metrics.json").read_text())
        partial["per_run"] = {f: [row[:resumed_after] for row in rows]
                              for f, rows in partial["per_run"].items()}
        partial.update(completed_updates=resumed_after, final=None)
        (live_dir / "metrics.json").write_text(json.dumps(partial))
        rundir.read_metrics(live_dir)  # a valid metrics.json
    live_rrd = tmp_path / "live.rrd"
    with viz.recording(viz.check_sinks(live_rrd)) as stream:
        live = viz.LiveRun(stream.rec, live_dir)
        live.start()
        live({"phase": "fit", "evaluated_update": 0, "per_run": {}})  # the baseline's fit: not shown
        for u in range(resumed_after, 3):
            live({"phase": "learn", "evaluated_update": u,
                  "per_run": {f: state["metrics"][f][u] for f in viz_live._curve_fields()}})
        shutil.copy(path / "metrics.json", live_dir / "metrics.json")  # train writes it at the end
        summary = live.finish()
    assert not list(live_rrd.parent.glob(".*partial*"))
    view = viz.save([path], tmp_path / "view.rrd")["inputs"][0]
    got, want = viz.summarize_rrd(live_rrd), viz.summarize_rrd(tmp_path / "view.rrd")
    root = "/" + path.name
    assert summary["entity"] == root and summary["updates"] == 3 and not summary["warnings"]
    assert {g: b["run"] for g, b in summary["best"].items()} == {g: b["run"] for g, b in view["best"].items()}
    assert sorted(k for k in got if k.startswith(root)) == sorted(k for k in want if k.startswith(root))
    for k, e in want.items():
        if k.startswith(root):
            assert (got[k]["rows"], got[k]["times"]) == (e["rows"], e["times"]), k
    curves = [k for k in want if k.startswith(f"{root}/curves/")]
    assert len(curves) == 4 * len(doc["groups"])
    for k in curves:  # one row per learning update (and the final trial), the same values
        assert got[k]["times"][viz.UPDATE_TIMELINE] == list(range(got[k]["rows"]))
        assert (read_component(live_rrd, k, "Scalars:scalars")
                == read_component(tmp_path / "view.rrd", k, "Scalars:scalars")), k
    assert got["__blueprints__"]["count"] == 1
    assert _blueprint_timelines(live_rrd) == [viz.UPDATE_TIMELINE]


@pytest.mark.parametrize("walks", ["checkpoints", "end"])
def test_live_run_walks_at_every_checkpoint(tmp_path, run_dir, walks):
    """Progress dicts that mark evaluated updates 1 and 2 as checkpointed (the via-points of
    learning updates 2 and 3), with theta: each group's best walk so far under checkpoint_walks/ on
    the checkpoint_walk timeline, the second stretch after the first (trial + 1 s), one info line
    per checkpoint naming the update; everything else as `view DIR`. walks="end": none."""
    import shutil

    path, doc, setup, state = run_dir
    live_dir = tmp_path / "live" / path.name
    shutil.copytree(path, live_dir)
    (live_dir / "metrics.json").unlink()
    rrd = tmp_path / "live.rrd"
    theta = np.asarray(state["theta"])
    with viz.recording(viz.check_sinks(rrd)) as stream:
        live = viz.LiveRun(stream.rec, live_dir, walks=walks)
        live.start()
        for u in range(3):
            live({"phase": "learn", "evaluated_update": u, "checkpoint": u in (1, 2),
                  "theta": theta + 0.001 * u,
                  "per_run": {f: state["metrics"][f][u] for f in viz_live._curve_fields()}})
        shutil.copy(path / "metrics.json", live_dir / "metrics.json")
        live.finish()
    got = viz.summarize_rrd(rrd)
    root = "/" + path.name
    extra = sorted(k for k in got if k.startswith(f"{root}/checkpoint_walks"))
    viz.save([path], tmp_path / "view.rrd")
    want = viz.summarize_rrd(tmp_path / "view.rrd")
    assert sorted(k for k in got if k.startswith(root) and k not in extra) == sorted(
        k for k in want if k.startswith(root))
    if walks == "end":
        assert extra == []
        return
    seconds = setup.spec.seconds
    groups = [viz.entity_part(g) for g in doc["groups"]]
    info = got[f"{root}/checkpoint_walks/info"]
    assert info["rows"] == 2 and info["timelines"] == [viz.CHECKPOINT_WALK_TIMELINE]
    texts = [t[0] if isinstance(t, list) else t  # one text per row
             for t in read_component(rrd, f"{root}/checkpoint_walks/info", "TextLog:text")]
    assert [t.split(" (checkpoint)")[0] for t in texts] == ["learning update 2", "learning update 3"]
    for g in groups:
        d = got[f"{root}/checkpoint_walks/{g}/distance"]
        steps = d["rows"] // 2  # two walks of equal length
        assert d["rows"] == 2 * steps and d["timelines"] == [viz.CHECKPOINT_WALK_TIMELINE]
        torso = got[f"{root}/checkpoint_walks/{g}/robot/bodies/torso"]
        assert torso["rows"] == d["rows"]
    times = got[f"{root}/checkpoint_walks/{groups[0]}/distance"]["times"][viz.CHECKPOINT_WALK_TIMELINE]
    first, second = times[:len(times) // 2], times[len(times) // 2:]
    assert max(first) <= seconds + 1e-6 and min(second) >= seconds + 1.0 - 1e-6
    np.testing.assert_allclose(np.asarray(second) - (seconds + 1.0), first, atol=1e-6)


def _blueprint_timelines(rrd) -> list:
    from rerun.chunk import RrdReader

    reader = RrdReader(str(rrd))
    (blueprint,) = reader.blueprints()
    timelines = []
    for chunk in reader.stream(store=blueprint).to_chunks():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.endswith("TimePanelBlueprint:timeline"):
                timelines += [v for v in batch.column(name).to_pylist() if v is not None]
    return [t if isinstance(t, str) else t[0] for t in timelines]


def test_live_training_keeps_the_rrd_on_ctrl_c_and_drops_it_on_an_error(tmp_path, run_dir):
    path, *_ = run_dir
    kept = tmp_path / "kept.rrd"
    with pytest.raises(KeyboardInterrupt):
        with viz.live_training(viz.check_sinks(kept), path):
            raise KeyboardInterrupt
    s = viz.summarize_rrd(kept)  # complete: its curves (from metrics.json) and the walks
    assert any(k.startswith(f"/{path.name}/walks/") for k in s)
    dropped = tmp_path / "dropped.rrd"
    with pytest.raises(ConfigError):
        with viz.live_training(viz.check_sinks(dropped), path):
            raise ConfigError("x")
    assert not dropped.exists() and not list(tmp_path.glob(".*partial*"))
