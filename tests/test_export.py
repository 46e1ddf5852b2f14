"""mjx-imitation export: run selection, JSON/CSV layout, servo map, refusals, round trip to play.

The run directory is built here with rundir's own pieces (config.yaml, orbax checkpoints through
rundir.Checkpointer of rundir.empty_state trees, metrics.json from rundir.build_metrics) and made-up
learned parameters, so
no MJX update is compiled (that takes minutes on CPU). Set MJX_IMITATION_EXPORT_RUN=DIR to also
run the round trip on a real `mjx-imitation train` run directory.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import types
from pathlib import Path

import jax
import numpy as np
import pytest

from mjx_imitation import config as config_lib
from mjx_imitation import engine_mujoco, export, playback, robot, rollout, rundir, viapoint_files, viapoints
from mjx_imitation.cli import export as export_cli
from mjx_imitation.errors import ConfigError, InputFileError, MjxImitationError

NAMES = list(robot.JOINT_NAMES)
J = len(NAMES)
CONFIG = {
    "seed": 0,
    "motion": "walk",
    "checkpoint_every": 1,
    "trial": {"walking_steps": 2},
    "learning": {"num_policies": 2, "num_updates": 2},
    "sweep": {"w_s": [0.0, 0.6], "runs_per_weight": 2, "baseline": True, "baseline_fit_updates": 1},
}
# Runs: 0 w_S=0.0,seed=0 (a servo-speed violation), 1 w_S=0.0,seed=1 (the right knee held at 145
# deg: joint range and servo range), 2 w_S=0.6,seed=0, 3 w_S=0.6,seed=1 (best final E_M),
# 4 baseline,seed=0, 5 baseline,seed=1 (best baseline).
FINAL_E_M = np.array([0.01, 0.02, 0.03, 0.05, 0.035, 0.04], np.float32)
STEP2_E_M = np.array([0.01, 0.02, 0.06, 0.03, 0.02, 0.02], np.float32)  # best: run 2


def _ranges():
    return robot.joint_ranges_deg(robot.load_model())


def _set_param(layout, theta, viapoint, joint, deg):
    j = NAMES.index(joint)
    sel = layout.joint_index == j
    if viapoint is not None:
        sel &= layout.viapoint_index == viapoint
    theta[sel] = np.float32(np.deg2rad(deg))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    cfg = config_lib.load(CONFIG)
    rd = rundir.RunDir(out)
    rd.write_config(cfg)
    setup = rundir.Setup.of(cfg)
    layout, runs, model = setup.layout, setup.runs, setup.model
    tree = rundir.empty_state(setup)
    rng = np.random.default_rng(0)
    F, U = setup.fit_updates, cfg.learning.num_updates
    for f in rundir.metric_fields():  # learning update 0's via-points (not exported here)
        tree["metrics"][f][0] = rng.uniform(0.0, 0.01, runs.count).astype(np.float32)
    thetas = {}
    with rundir.Checkpointer(out / "checkpoints") as ckpt:
        for step, e_m in ((2, STEP2_E_M), (3, FINAL_E_M)):
            noise = np.deg2rad(rng.uniform(-1.5, 1.5, size=tree["theta"].shape))
            theta = np.clip(layout.theta0() + noise, layout.lower, layout.upper).astype(np.float32)
            _set_param(layout, theta[0], 4, "left_knee_pitch", 120.0)  # 64 -> 120 deg in 67 ms
            _set_param(layout, theta[1], None, "right_knee_pitch", 145.0)
            tree["theta"] = theta
            u = step - F  # the learning update these via-points belong to
            trial = {f: rng.uniform(0.0, 0.01, runs.count).astype(np.float32) for f in rundir.metric_fields()}
            trial["e_m"] = e_m
            if u < U:  # measured by update u + 1 (per_run[u])
                for f in rundir.metric_fields():
                    tree["metrics"][f][u] = trial[f]
            else:  # the final via-points' own trial
                tree["final"] = {f: trial[f] for f in rundir.trial_fields()}
                tree["final_done"] = np.asarray(1, np.int32)
            tree["step"] = np.asarray(step, np.int32)
            ckpt.save(step, tree)
            thetas[step] = theta.copy()
    rd.write_metrics(rundir.build_metrics(setup, tree, {}, {}))
    return types.SimpleNamespace(path=out, layout=layout, runs=runs, thetas=thetas, model=model)


def _checkpoint_set(layout, theta) -> viapoints.ViaPointSet:
    b = layout.base
    return viapoints.from_arrays(b.times, layout.angles_of(theta), loop=b.loop, period=b.period,
                                 velocity_rule=b.velocity_rule, steps_per_cycle=b.steps_per_cycle)


def _parser():
    parser = argparse.ArgumentParser(prog="mjx-imitation")
    export_cli.add_parser(parser.add_subparsers(dest="command", required=True))
    return parser


def _main(argv) -> int:
    """What cli.main does with a subcommand: MjxImitationError -> one error line, exit code 2."""
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except MjxImitationError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


# ------------------------------------------------------------------------------ run selection


def test_default_run_is_the_best_final_e_m(run_dir, tmp_path, capsys):
    out = tmp_path / "walk.json"
    assert _main(["export", str(run_dir.path), "--format", "json", "--out", str(out)]) == 0
    line = capsys.readouterr().out
    assert line.startswith(f"wrote {out} (json): run w_S=0.6,seed=1 (best final E_M (0.05 m at update 2) "
                           "of all runs), checkpoint step 3 (learning update 2); 15 via-points x 17 joints")
    doc = json.loads(out.read_text())
    prov = doc["metadata"]["provenance"]
    assert prov["run"] == {"label": "w_S=0.6,seed=1", "index": 3, "group": "w_S=0.6", "w_s": 0.6,
                           "w_d": 0.4, "seed": 1, "baseline": False, "control": False}
    assert prov["checkpoint_step"] == 3 and prov["update"] == 2 and prov["baseline_fit_updates"] == 1
    assert prov["metrics"]["source"] == "metrics.json final" and prov["metrics"]["update"] == 2
    assert prov["metrics"]["e_m"] == pytest.approx(0.05, abs=1e-6)
    assert prov["config"] == config_lib.load(CONFIG).to_dict()
    assert prov["exported_by"] == "mjx_imitation 0.1.0" and prov["exported_at"].endswith("+00:00")
    assert prov["source"] == str(run_dir.path.resolve())
    assert prov["checkpoint"] == str((run_dir.path / "checkpoints" / "3").resolve())


@pytest.mark.parametrize(
    "selector,index,how",
    [
        ("w_S=0.6,seed=0", 2, "--run w_S=0.6,seed=0"),
        ("baseline,seed=1", 5, "--run baseline,seed=1"),
        ("seed=0, w_S=0", 0, "--run seed=0, w_S=0"),
        ("index=4", 4, "--run index=4"),
        ("baseline", 5, "best final E_M (0.04 m at update 2) of the runs matching --run baseline"),
        ("w_S=0.6", 3, "best final E_M (0.05 m at update 2) of the runs matching --run w_S=0.6"),
    ],
)
def test_run_selector(run_dir, selector, index, how):
    ckpt = rundir.load_checkpoint(run_dir.path)
    assert rundir.select_run(ckpt, selector) == (index, how)


def test_unknown_run_lists_the_runs(run_dir, tmp_path):
    with pytest.raises(ConfigError) as e:
        export.export(run_dir.path, tmp_path / "x.json", run="w_S=0.7,seed=0")
    assert str(e.value) == (
        f"--run w_S=0.7,seed=0: no such run in {run_dir.path}; its runs: w_S=0.0,seed=0 (index=0), "
        "w_S=0.0,seed=1 (index=1), w_S=0.6,seed=0 (index=2), w_S=0.6,seed=1 (index=3), "
        "baseline,seed=0 (index=4), baseline,seed=1 (index=5)"
    )
    with pytest.raises(ConfigError, match=r"^--run w_S=0\.6,sed=1: cannot read 'sed=1' \(expected"):
        export.export(run_dir.path, tmp_path / "x.json", run="w_S=0.6,sed=1")
    assert not (tmp_path / "x.json").exists()


def test_one_checkpoint_by_path(run_dir, tmp_path):
    out = tmp_path / "step2.json"
    summary = export.export(run_dir.path / "checkpoints" / "2", out)
    assert (summary["step"], summary["update"], summary["run"]) == (2, 1, "w_S=0.6,seed=0")
    loaded = playback.load_motion(out, run_dir.model)
    np.testing.assert_allclose(loaded.angles, export.export_angles_deg(
        run_dir.layout.angles_of(run_dir.thetas[2][2]), _ranges()) * np.pi / 180, atol=1e-12)
    with pytest.raises(InputFileError) as e:
        export.export(run_dir.path / "checkpoints" / "9", out)
    assert str(e.value) == f"{run_dir.path / 'checkpoints' / '9'}: no such checkpoint (the run's checkpoints: 2, 3)"
    with pytest.raises(InputFileError, match="not a training run directory"):
        export.export(tmp_path, out)


# ------------------------------------------------------------------------------ round trip


def test_json_round_trip_is_the_checkpoint_trajectory(run_dir, tmp_path):
    out = tmp_path / "walk.json"
    export.export(run_dir.path, out, run="w_S=0.6,seed=0")
    doc = json.loads(out.read_text())
    assert doc["time_unit"] == "ms" and doc["joints"] == NAMES and doc["loop"] is True
    assert doc["period"] == 1000.0 and doc["velocity_rule"] == "neighbours" and doc["steps_per_cycle"] == 2
    assert [vp["time"] for vp in doc["viapoints"]][:3] == [0.0, 66.667, 133.333]  # milliseconds
    theta = run_dir.thetas[3][2]
    want_deg = np.rad2deg(run_dir.layout.angles_of(theta))
    got_deg = np.array([vp["angles"] for vp in doc["viapoints"]])
    np.testing.assert_allclose(got_deg, want_deg, atol=1e-6)  # degrees, all 17 joints

    loaded = viapoint_files.load(out, NAMES, _ranges())
    also = playback.load_motion(out)
    np.testing.assert_array_equal(loaded.angles, also.angles)
    ck = _checkpoint_set(run_dir.layout, theta)
    np.testing.assert_allclose(loaded.times, ck.times, rtol=0, atol=1e-15)
    assert loaded.period == ck.period and loaded.loop and loaded.steps_per_cycle == 2
    ts = np.arange(0, 2001) / 1000.0  # two cycles, 1 ms apart, seam included
    for x64 in (False, True):
        with jax.enable_x64(x64):
            a = np.asarray(viapoints.sample(loaded, ts), np.float64)
            b = np.asarray(viapoints.sample(ck, ts), np.float64)
        assert np.max(np.abs(a - b)) < 1e-6


def test_playing_the_export_is_playing_the_checkpoint(run_dir, tmp_path):
    out = tmp_path / "walk.json"
    export.export(run_dir.path, out)  # the default: w_S=0.6,seed=1
    ck = _checkpoint_set(run_dir.layout, run_dir.thetas[3][3])
    played = playback.play(out, engine="mujoco", steps=2)
    model = robot.load_model()
    spec = rollout.RolloutSpec.from_seconds(playback.default_seconds(ck, 2), robot.PhysicsConfig())
    want_traj = engine_mujoco.play_mujoco(model, ck, spec)
    want = playback.summarize(ck, want_traj, spec, "mujoco")
    assert played["motion"] == "walk-w_S=0.6-seed1"
    for key, value in want.items():
        if key != "motion":
            assert played[key] == pytest.approx(value, abs=1e-6), key
    got_traj = engine_mujoco.play_mujoco(model, playback.load_motion(out, model), spec)
    for key in ("base_pos", "heading", "distance", "link_postures"):
        np.testing.assert_allclose(got_traj[key], want_traj[key], atol=1e-6, err_msg=key)
    np.testing.assert_array_equal(got_traj["fell"], want_traj["fell"])


def test_csv_layout(run_dir, tmp_path):
    out = tmp_path / "walk.csv"
    export.export(run_dir.path, out, run="baseline,seed=0")
    lines = out.read_text().splitlines()
    assert lines[0] == "# mjx_imitation via-point export (format mjx_imitation.export/1)"
    header = next(line for line in lines if not line.startswith("#"))
    assert header.split(",") == ["time_ms", *NAMES, *(f"servo{i}" for i in range(17))]
    assert len([line for line in lines if not line.startswith("#")]) == 1 + 15
    csv = export.read_csv(out)
    assert csv["name"] == "walk-baseline-seed0" and csv["time_unit"] == "ms" and csv["angle_unit"] == "deg"
    assert csv["loop"] is True and csv["period_ms"] == 1000.0 and csv["velocity_rule"] == "neighbours"
    assert csv["provenance"]["run"]["label"] == "baseline,seed=0"
    assert csv["provenance"]["metrics"]["e_m"] == pytest.approx(0.035, abs=1e-6)
    assert csv["servo"]["ids"] == list(range(17)) and "viapoints" not in csv["servo"]
    # the same numbers as the JSON export of that run
    js = tmp_path / "walk.json"
    export.export(run_dir.path, js, run="baseline,seed=0")
    doc = json.loads(js.read_text())
    np.testing.assert_array_equal(csv["time_ms"], [vp["time"] for vp in doc["viapoints"]])
    np.testing.assert_array_equal(csv["angles_deg"], [vp["angles"] for vp in doc["viapoints"]])
    np.testing.assert_array_equal(csv["servo_units"], doc["metadata"]["servo"]["viapoints"])
    np.testing.assert_array_equal(csv["servo_units"], export.load_servo_map().to_units(csv["angles_deg"]))


def test_json_needs_the_json_suffix(run_dir, tmp_path):
    with pytest.raises(ConfigError) as e:
        export.export(run_dir.path, tmp_path / "walk.yaml", fmt="json")
    assert str(e.value) == (f"--out {tmp_path / 'walk.yaml'}: a JSON export must end in .json (then it "
                            "is a via-point file that mjx-imitation play reads)")
    assert _main(["export", str(run_dir.path), "--out", str(tmp_path / "w.txt")]) == 2


# ------------------------------------------------------------------------------ refusals


def test_refuses_joint_range_and_servo_range_and_says_where(run_dir, tmp_path, capsys):
    out = tmp_path / "bad.json"
    rc = _main(["export", str(run_dir.path), "--run", "w_S=0.0,seed=1", "--out", str(out)])
    assert rc == 2 and not out.exists()
    err = capsys.readouterr().err
    assert err == (
        f"error: {run_dir.path}: export refused: run w_S=0.0,seed=1 breaks a joint range and a servo "
        "range: right_knee_pitch at 0 ms: 145.000 deg, outside its joint range [-5, 140] deg (1011 "
        "samples from 0 to 1000 ms); servo 14 (right_knee_pitch) at 0 ms: 11796 units, outside its "
        "range [7352, 11500] units (1011 samples from 0 to 1000 ms) (trajectory checked every 1 ms)\n"
    )


def test_refuses_the_servo_speed_limit_of_a_learned_walk(run_dir, tmp_path):
    with pytest.raises(export.ExportRefusedError) as e:
        export.export(run_dir.path, tmp_path / "bad.csv", run="w_S=0.0,seed=0")
    (v,) = e.value.violations
    assert (v.kind, v.joint) == ("servo speed", "left_knee_pitch")
    # the worst sample is where a dense look at the trajectory finds the peak speed
    ck = _checkpoint_set(run_dir.layout, run_dir.thetas[3][0])
    ts = np.arange(0, 1001) / 1000.0
    with jax.enable_x64(True):
        _, vel = viapoints.sample(ck, ts, with_velocity=True)
    speed = np.abs(np.rad2deg(np.asarray(vel)[:, NAMES.index("left_knee_pitch")]))
    assert v.time_ms == pytest.approx(float(np.argmax(speed)), abs=1.0)
    assert v.value == pytest.approx(speed.max(), rel=1e-3) and v.value > 428.6
    assert str(e.value) == (
        f"{run_dir.path}: export refused: run w_S=0.0,seed=0 breaks the servo speed limit: "
        f"left_knee_pitch at {export.format_ms(v.time_ms)} ms: {v.value:.1f} deg/s, over the servo speed "
        f"limit 428.6 deg/s ({v.samples} samples from {export.format_ms(v.first_ms)} to "
        f"{export.format_ms(v.last_ms)} ms) (trajectory checked every 1 ms)"
    )
    assert not (tmp_path / "bad.csv").exists()


def test_servo_saturation_allowed_on_request(run_dir, tmp_path, capsys):
    # the same walk as above: refused without the flag, written with it, the saturation listed
    out = tmp_path / "sat.json"
    summary = export.export(run_dir.path, out, run="w_S=0.0,seed=0", allow_saturation=True)
    assert summary["saturated_joints"] == ["left_knee_pitch"]
    checks = json.loads(out.read_text())["metadata"]["checks"]
    (line,) = checks["servo_speed_saturated"]
    assert line.startswith("left_knee_pitch at ") and "over the servo speed limit 428.6 deg/s" in line
    assert checks["max_speed_deg_s"]["left_knee_pitch"] > checks["servo_speed_limit_deg_s"]
    # a run that also breaks a range is still refused
    with pytest.raises(export.ExportRefusedError, match="breaks a joint range"):
        export.export(run_dir.path, tmp_path / "x.json", run="w_S=0.0,seed=1", allow_saturation=True)
    assert _main(["export", str(run_dir.path), "--run", "w_S=0.0,seed=0", "--out",
                     str(tmp_path / "sat2.csv"), "--allow-servo-saturation"]) == 0
    assert "servo saturation allowed: left_knee_pitch exceed the speed limit" in capsys.readouterr().out


def test_robustness_set_plays_the_exported_viapoints(run_dir, monkeypatch):
    # the report's replay (robustness.replay_theta) and export's play one and the same via-point set
    from mjx_imitation import robustness

    seen = []
    monkeypatch.setattr(robustness, "replay",
                        lambda physics, viaset, seconds, *rest, **kw: seen.append(viaset) or "played")
    restored = rundir.restore(run_dir.path)
    ckpt = rundir.load_checkpoint(run_dir.path)
    for r in range(ckpt.runs.count):
        assert robustness.replay_theta(restored.setup, np.asarray(restored.state["theta"])[r]) == "played"
        exported, _, _, _ = export.export_viaset(ckpt, r)
        np.testing.assert_array_equal(seen[-1].angles, exported.angles)
        np.testing.assert_array_equal(seen[-1].times, exported.times)
        assert seen[-1].period == exported.period and seen[-1].loop == exported.loop


def _one_joint(times, knee_deg, **kw):
    angles = np.zeros((len(times), J))
    angles[:, NAMES.index("left_knee_pitch")] = np.deg2rad(knee_deg)
    return viapoints.from_arrays(times, angles, **kw)


def test_speed_limit_exact_message():
    # 0 -> 60 deg in 200 ms, resting at both ends: peak speed 1.5 * 60 / 0.2 = 450 deg/s at 100 ms.
    motion = _one_joint([0.0, 0.2], [0.0, 60.0], velocity_rule="zero")
    violations, checks = export.check_motion(motion, _ranges(), export.load_servo_map())
    assert export.refusal_message("crouch.json", "test", violations, 1.0) == (
        "crouch.json: export refused: run test breaks the servo speed limit: left_knee_pitch at 100 ms: "
        "450.0 deg/s, over the servo speed limit 428.6 deg/s (43 samples from 79 to 121 ms) "
        "(trajectory checked every 1 ms)"
    )
    assert checks["max_speed_deg_s"]["left_knee_pitch"] == pytest.approx(450.0)
    assert checks["servo_speed_limit_deg_s"] == pytest.approx(60 / 0.14)
    # 0 -> 50 deg in 200 ms peaks at 375 deg/s: fine
    assert export.check_motion(_one_joint([0.0, 0.2], [0.0, 50.0], velocity_rule="zero"), _ranges())[0] == []


def test_joint_limit_between_via_points_exact_message():
    # Via-points inside the range (0, 140, 140 deg), but the cubic after the middle one overshoots
    # 140 by 70 * 4/27 = 10.37 deg at 2/3 s.
    motion = _one_joint([0.0, 0.5, 1.0], [0.0, 140.0, 140.0])
    violations, _ = export.check_motion(motion, _ranges())
    assert [v.describe() for v in violations] == [
        "left_knee_pitch at 667 ms: 150.370 deg, outside its joint range [-5, 140] deg "
        "(499 samples from 501 to 999 ms)"
    ]


def test_the_loop_seam_is_checked():
    # A loop whose only fast part is the way back from the last via-point to via-point 0.
    times = [0.0, 0.3, 0.6, 0.9]
    motion = _one_joint(times, [0.0, 30.0, 60.0, 90.0], loop=True, period=0.95, velocity_rule="zero")
    (v,) = export.check_motion(motion, _ranges())[0]
    assert v.kind == "servo speed" and 900 < v.time_ms < 950 and v.value == pytest.approx(1.5 * 90 / 0.05)


def test_clamp_only_float32_rounding_at_a_bound():
    ranges = _ranges()
    lo, hi = ranges["left_knee_pitch"]
    k = NAMES.index("left_knee_pitch")
    deg_in = [hi + 4e-6, hi + 0.01, lo - 4e-6, 20.1234567891]
    angles = np.zeros((len(deg_in), J))
    angles[:, k] = np.deg2rad(deg_in)
    deg = export.export_angles_deg(angles, ranges)
    assert deg[0, k] == hi and deg[2, k] == lo  # within 1e-5 deg of a bound (float32) -> the bound
    assert deg[1, k] == pytest.approx(hi + 0.01)  # a real excess is kept (and then refused)
    assert deg[3, k] == 20.123457  # rounded to 1e-6 deg
    for bound in (lo, hi):  # a float32 parameter clipped at its bound exports inside the range
        b = export.export_angles_deg(np.full((1, J), np.float32(np.deg2rad(bound)), np.float64), ranges)
        assert lo <= b[0, k] <= hi and abs(b[0, k] - bound) <= 1e-5


# ------------------------------------------------------------------------------ servo map


def test_default_servo_map_is_the_documented_one():
    smap = export.load_servo_map()
    model = robot.load_model()
    assert smap.ids.tolist() == list(range(17)) and smap.integer_units
    for j, name in enumerate(NAMES):
        axis = model.jnt_axis[model.joint(name).id]
        assert smap.direction[j] == np.sign(axis[np.argmax(np.abs(axis))]), name
        lo, hi = robot.joint_ranges_deg(model)[name]
        ends = sorted(np.rint(7500 + 8000 / 270 * smap.direction[j] * np.array([lo, hi])))
        assert (smap.min[j], smap.max[j]) == (max(3500, ends[0]), min(11500, ends[1])), name
    np.testing.assert_array_equal(smap.zero_offset_deg, 0.0)
    np.testing.assert_array_equal(smap.center, 7500.0)
    np.testing.assert_allclose(smap.units_per_deg, 8000 / 270)
    deg = np.zeros(J)
    deg[NAMES.index("left_knee_pitch")] = 30.0  # +y axis: +888.9
    deg[NAMES.index("left_hip_pitch")] = 30.0  # -y axis: -888.9
    deg[NAMES.index("head_yaw")] = -135.0  # the servo's end
    units = smap.to_units(deg)
    assert units[NAMES.index("left_knee_pitch")] == 8389 and units[NAMES.index("left_hip_pitch")] == 6611
    assert units[NAMES.index("head_yaw")] == 3500 and units[NAMES.index("right_elbow")] == 7500


def _map_text(**changes) -> str:
    rows = []
    for i, n in enumerate(NAMES):
        entry = {"id": i, "direction": 1, "min": 0, "max": 3000}
        entry.update(changes.get(n, {}))
        rows.append(f"  {n}: {json.dumps(entry)}")
    return ("integer_units: false\ndefaults: {center: 1500, units_per_deg: 10.0, zero_offset_deg: 0}\n"
            "joints:\n" + "\n".join(rows) + "\n")


def test_servo_map_conversion_with_offset_and_direction(tmp_path):
    f = tmp_path / "map.yaml"
    f.write_text(_map_text(left_knee_pitch={"id": 20, "direction": -1, "zero_offset_deg": 2.5},
                           head_yaw={"units_per_deg": 11.375}))
    smap = export.load_servo_map(f)
    deg = np.zeros((2, J))
    deg[:, NAMES.index("left_knee_pitch")] = [0.0, 40.0]
    deg[:, NAMES.index("head_yaw")] = [0.0, -10.01]
    units = smap.to_units(deg)
    np.testing.assert_allclose(units[:, NAMES.index("left_knee_pitch")], [1525.0, 1500 + 10 * (-40 + 2.5)])
    np.testing.assert_allclose(units[:, NAMES.index("head_yaw")], [1500.0, 1500 - 113.86375])
    assert smap.ids[NAMES.index("left_knee_pitch")] == 20
    assert smap.describe()["joints"]["left_knee_pitch"] == {
        "id": 20, "direction": -1, "zero_offset_deg": 2.5, "units_per_deg": 10.0, "center": 1500,
        "min": 0, "max": 3000}
    # a motion inside the joints' ranges but outside a servo's is refused
    tight = tmp_path / "tight.yaml"
    tight.write_text(_map_text(left_knee_pitch={"max": 1800}))
    motion = _one_joint([0.0, 1.0], [0.0, 40.0])
    (v,) = export.check_motion(motion, _ranges(), export.load_servo_map(tight))[0]
    assert v.describe().startswith("servo 9 (left_knee_pitch) at ")
    assert v.value > 1800 and v.lower == 0 and v.upper == 1800


@pytest.mark.parametrize(
    "changes,message",
    [
        ({"head_yaw": {"id": 3}}, "joints.left_elbow.id: servo id 3 is also the id of head_yaw"),
        ({"head_yaw": {"direction": 2}}, "joints.head_yaw.direction: expected 1 or -1, got 2"),
        ({"head_yaw": {"min": 10, "max": 10}}, "joints.head_yaw: min 10.0 must be below max 10.0"),
        ({"head_yaw": {"units_per_deg": 0}}, "joints.head_yaw.units_per_deg: must be > 0, got 0.0"),
        ({"head_yaw": {"id": -1}}, "joints.head_yaw.id: expected an integer >= 0, got -1"),
        ({"head_yaw": {"centre": 1}}, "joints.head_yaw: unknown key 'centre' (expected id, direction, "
                                      "zero_offset_deg, units_per_deg, center, min, max); did you mean 'center'?"),
    ],
)
def test_bad_servo_map(tmp_path, changes, message):
    f = tmp_path / "map.yaml"
    f.write_text(_map_text(**changes))
    with pytest.raises(InputFileError) as e:
        export.load_servo_map(f)
    assert str(e.value) == f"{f}: {message}"


def test_servo_map_must_cover_every_joint(tmp_path):
    f = tmp_path / "map.yaml"
    f.write_text("\n".join(line for line in _map_text().splitlines() if "right_ankle_roll" not in line))
    with pytest.raises(InputFileError) as e:
        export.load_servo_map(f)
    assert str(e.value) == f"{f}: joints: missing joints right_ankle_roll (every joint of the model needs a servo)"
    f.write_text(_map_text().replace("head_yaw:", "head_yawn:"))
    with pytest.raises(InputFileError, match=r"joints: unknown joint 'head_yawn'; did you mean 'head_yaw'\?"):
        export.load_servo_map(f)


# ------------------------------------------------------------------------------ via-point format


def test_viapoint_files_in_milliseconds(tmp_path):
    f = tmp_path / "crouch.yaml"
    f.write_text("time_unit: ms\nloop: true\nperiod: 1500\njoints: [left_knee_pitch]\n"
                 "metadata: {note: anything, nested: {a: [1, 2]}}\n"
                 "viapoints:\n  - {time: 0, angles: [10]}\n  - {time: 500.5, angles: [30]}\n")
    v = viapoint_files.load(f, NAMES)
    np.testing.assert_array_equal(v.times, [0.0, 0.5005])
    assert v.period == 1.5
    seconds = tmp_path / "crouch_s.yaml"
    seconds.write_text("loop: true\nperiod: 1.5\njoints: [left_knee_pitch]\n"
                       "viapoints:\n  - {time: 0, angles: [10]}\n  - {time: 0.5005, angles: [30]}\n")
    w = viapoint_files.load(seconds, NAMES)  # no time_unit: seconds, as before
    np.testing.assert_array_equal(w.times, v.times)
    np.testing.assert_array_equal(w.angles, v.angles)


@pytest.mark.parametrize(
    "line,message",
    [
        ("time_unit: us", "time_unit: unknown unit 'us' (expected 's' or 'ms')"),
        ("time_unit: 1000", "time_unit: unknown unit a number (expected 's' or 'ms')"),
        ("metadata: [1, 2]", "metadata: expected a mapping, got a list"),
        ("time_units: ms", "unknown key 'time_units' (expected name, loop, period, velocity_rule, "
                           "steps_per_cycle, joints, viapoints); did you mean 'time_unit'?"),
    ],
)
def test_bad_time_unit_or_metadata(tmp_path, line, message):
    f = tmp_path / "m.yaml"
    f.write_text(f"{line}\njoints: [left_knee_pitch]\nviapoints:\n  - {{time: 0, angles: [10]}}\n")
    with pytest.raises(InputFileError) as e:
        viapoint_files.load(f, NAMES)
    assert str(e.value) == f"{f}: {message}"


# ------------------------------------------------------------------------------ the command


def test_help_text():
    parser = argparse.ArgumentParser(prog="mjx-imitation")
    text = export_cli.add_parser(parser.add_subparsers()).format_help()
    for option in ("DIR|CHECKPOINT", "--run", "--format", "--out", "--servo-map", "--check-step-ms"):
        assert option in text


def _cli_has_export() -> bool:
    from mjx_imitation import cli

    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return "export" in sub.choices


@pytest.mark.skipif(not _cli_has_export(), reason="the cli does not register export yet")
def test_cli_export_and_play(run_dir, tmp_path):
    out = tmp_path / "walk.json"
    cmd = [sys.executable, "-m", "mjx_imitation.cli"]
    proc = subprocess.run([*cmd, "export", str(run_dir.path), "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"wrote {out} (json): run w_S=0.6,seed=1")
    proc = subprocess.run([*cmd, "play", str(out), "--engine", "mujoco", "--steps", "2"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["motion"] == "walk-w_S=0.6-seed1"
    proc = subprocess.run([*cmd, "export", str(run_dir.path), "--run", "w_S=0.0,seed=1", "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.startswith(f"error: {run_dir.path}: export refused: run w_S=0.0")
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


@pytest.mark.skipif(not os.environ.get("MJX_IMITATION_EXPORT_RUN"), reason="set MJX_IMITATION_EXPORT_RUN=DIR")
def test_real_run_directory_round_trip(tmp_path):
    src = Path(os.environ["MJX_IMITATION_EXPORT_RUN"])
    out = tmp_path / "real.json"
    summary = export.export(src, out)
    run = rundir.restore(src)
    layout, runs, tree = run.setup.layout, run.setup.runs, run.state
    index = json.loads(out.read_text())["metadata"]["provenance"]["run"]["index"]
    assert summary["run"] == rundir.run_label(runs, index)
    ck = _checkpoint_set(layout, tree["theta"][index])
    ts = np.arange(0, 2001) / 1000.0
    a = np.asarray(viapoints.sample(playback.load_motion(out), ts))
    assert np.max(np.abs(a - np.asarray(viapoints.sample(ck, ts)))) < 1e-6
