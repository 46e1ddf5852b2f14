"""Tests of mjx_imitation.segmentation (paper Sec. 3): recognition, segmentation, period, API, CLI.

The repertoire is built once per test run (MuJoCo C playback of the via-point files, ~5 s); the
demonstrator gives recordings with exact ground truth. CPU only.
"""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import MOCAP_DIR, demo_recording
from mjx_imitation import cli, demonstrator as dm, mocap, segmentation as sg, similarity as sim
from mjx_imitation.errors import RecordingTooShortError
from mjx_imitation.segmentation import core


@pytest.fixture(scope="session")
def default_demo():
    return dm.demonstrate(dm.default_script(), seed=3)


def test_repertoire_modules(rep):
    assert rep.names == ("stand", "walk", "bow", "wave_right", "wave_left", "wave_left_sweep",
                         "wave_right_sweep")
    assert rep.periodic == (False, True, False, True, True, True, True)
    # the sweeps are second styles of the waves (their via-point files' `motion` key)
    assert rep.module_motions == ("stand", "walk", "bow", "wave_right", "wave_left", "wave_left",
                                  "wave_right")
    assert rep.motion_names == ("stand", "walk", "bow", "wave_right", "wave_left")
    assert rep.period_of("walk") == pytest.approx(1.0, abs=0.02)
    assert rep.period_of("bow") is None
    # recorded from the simulation: unit postures, the wave moves the right forearm most
    phi = np.asarray(rep.cyc_phi)
    assert np.allclose(np.linalg.norm(phi, axis=-1), 1.0, atol=1e-4)
    sig = np.asarray(rep.cyc_sigma)[rep.cyc_index.index(rep.names.index("wave_right"))]
    assert int(np.argmax(sig)) == 6  # ELBOW_RIGHT->WRIST_RIGHT
    # ... with the forearm up (the "hello" wave), swinging side to side
    fa = np.asarray(rep.cyc_phi)[rep.cyc_index.index(rep.names.index("wave_right")), :, 6]
    assert fa[:, 2].mean() > 0.8 and np.ptp(fa[:, 0]) > 1.0


def test_activity_mismatch_compares_the_pattern_up_to_a_scale():
    floor = 0.05
    robot = jnp.asarray([0.15, 0.05, 0.25])  # activity above the floor: 0.1, 0, 0.2
    human = floor + 3.0 * (robot - floor)  # the same links moving three times as much
    assert float(core._activity_mismatch(human, robot, floor, (1.0, 2.0, 3.0))) == pytest.approx(0.0, abs=1e-6)
    assert float(core._activity_mismatch(human, robot, floor, (1.0,))) == pytest.approx((0.2 + 0.4) / 3)
    # a different pattern stays apart at every scale
    other = jnp.asarray([0.05, 0.45, 0.05])
    assert float(core._activity_mismatch(other, robot, floor, (1.0, 2.0, 3.0))) > 0.1


def _held(rep, name, frac, n=90, seed=0):
    """n frames holding one posture of a periodic module (robot cycle fraction frac), plus noise."""
    j = rep.cyc_index.index(rep.names.index(name))
    pose = np.asarray(rep.cyc_phi[j, int(frac * int(rep.cyc_len[j]))])
    rng = np.random.default_rng(seed)
    phi = pose[None] + 0.003 * rng.standard_normal((n, 11, 3))
    return (phi / np.linalg.norm(phi, axis=-1, keepdims=True)).astype(np.float32)


def test_still_frames_keep_a_pose_that_only_a_periodic_module_has(rep):
    """A hand held up (waved only from the wrist: no link moves) is still a wave by its pose; a
    person standing still is not walking (still_s with still_margin)."""
    wave_up = _held(rep, "wave_right", 0.25)  # elbow 90 deg: forearm straight up
    mask = np.ones(len(wave_up), bool)
    names = np.asarray(rep.names)
    out = sg.segment_arrays(wave_up, mask, rep)
    assert np.all(names[np.asarray(out.label)] == "wave_right")
    barred = sg.segment_arrays(wave_up, mask, rep, sg.SegmentationConfig(still_margin=None))
    assert np.all(names[np.asarray(barred.label)] == "stand")
    stand = _held(rep, "walk", 0.0)  # a walking pose, held still
    out = sg.segment_arrays(stand, mask, rep)
    assert not np.any(names[np.asarray(out.label)] == "walk")


def test_default_script_accuracy_and_order(rep, default_demo):
    res = sg.segment_recording(demo_recording(default_demo), rep)
    acc = np.mean(res.label == default_demo.label)
    assert acc >= 0.90, acc
    order = [s.motion for s in res.segments]
    # The bow module counts only for frames its MOVING part covers (min_coverage): the upright
    # standing-still end of the demonstrator's bow segment may come out as a short stand run
    # after the bow. Allow exactly that, and check the person is upright there.
    segs = list(res.segments)
    k = order.index("bow")
    if k + 2 < len(order) and order[k + 1] == "stand" and order[k + 2] == "wave_left":
        st = segs[k + 1]
        assert st.end - st.start <= 1.5, st
        sel = (default_demo.time >= st.start) & (default_demo.time <= st.end)
        j = {n: i for i, n in enumerate(__import__("mjx_imitation").skeleton.JOINT_NAMES)}
        trunk = default_demo.joints[sel, j["SHOULDER_CENTER"]] - default_demo.joints[sel, j["HIP_CENTER"]]
        lean = np.degrees(np.arccos(trunk[:, 2] / np.linalg.norm(trunk, axis=1)))
        assert np.all(lean < 8.0), lean.max()
        order = order[: k + 1] + order[k + 2 :]
    assert order == ["stand", "wave_right", "walk", "bow", "wave_left", "stand"], order
    walk = [s for s in res.segments if s.motion == "walk"][0]
    assert walk.period == pytest.approx(1.1, rel=0.1)
    assert 0.0 <= walk.phase < 1.0
    assert [s for s in res.segments if s.motion == "bow"][0].period is None


def test_speed_change_walk_period_tracked(rep):
    demo = dm.demonstrate(dm.speed_change_walk_script(), seed=1)
    res = sg.segment_recording(demo_recording(demo), rep)
    assert np.mean(res.label == "walk") >= 0.98
    err = np.abs(res.period / demo.period - 1.0)
    assert np.all(np.isfinite(err))
    assert np.percentile(err, 95) < 0.10, np.percentile(err, 95)
    assert np.median(err) < 0.03
    # slows down every 10 s (Fig. 9a)
    med = [np.median(res.period[(demo.time >= a + 2) & (demo.time < a + 8)]) for a in (0, 10, 20)]
    assert med[0] < med[1] < med[2]


def test_walk_at_45_degrees(rep):
    demo = dm.demonstrate([dm.Segment("walk", 8.0)], heading_deg=45.0, seed=2)
    res = sg.segment_recording(demo_recording(demo), rep)
    assert np.mean(res.label == "walk") >= 0.95


def test_bank_matches_similarity_functions(rep):
    """The matmul formulation scores exactly what similarity.phase / aligned_similarity do."""
    cfg = sg.SegmentationConfig()
    demo = dm.demonstrate([dm.Segment("walk", 4.0)], seed=0)
    phi = np.asarray(jax.vmap(lambda j: __import__("mjx_imitation").skeleton.link_postures(j))(
        jnp.asarray(demo.joints[: cfg.window_frames], jnp.float32)))
    bank_p, bank_a = core._banks(rep, cfg, cfg.window_frames)
    speeds = core._period_speeds(cfg)
    j = rep.cyc_index.index(rep.names.index("walk"))
    big_p = float(rep.cyc_period_s[j])
    g = 9
    ph = sim.phase(phi, rep.cyc_phi[j], big_p / speeds[g], big_p, cfg.rate_hz, cfg.num_alpha,
                   cycle_frames=rep.cyc_len[j])
    s_bank = np.einsum("awnk,wnk->a", np.asarray(bank_p[j, g]), phi) / (11 * len(phi))
    np.testing.assert_allclose(s_bank, np.asarray(ph.s_alpha), atol=2e-5)
    k = rep.mot_index.index(rep.names.index("bow"))
    al = sim.aligned_similarity(phi, rep.mot_phi[k], frame_rate_hz=cfg.rate_hz,
                                robot_frame_rate_hz=rep.robot_rate_hz, num_speeds=cfg.num_speeds,
                                num_offsets=cfg.num_offsets, min_speed=cfg.min_speed,
                                max_speed=cfg.max_speed, robot_length=rep.mot_len[k])
    s_a = np.einsum("sownk,wnk->so", np.asarray(bank_a[k]), phi) / (11 * len(phi))
    np.testing.assert_allclose(s_a, np.asarray(al.s_grid), atol=1e-4)  # f32 time rounding


def test_python_api_example_and_outer_jit_vmap(rep, tmp_path):
    path = tmp_path / "demo.csv"
    dm.write(path, dm.demonstrate(dm.default_script()[:3], seed=4))
    # --- the README example ---
    from mjx_imitation import mocap, segmentation as sg  # noqa: F811
    rep = sg.build_repertoire()                               # robot modules, built once
    res = sg.segment_recording(mocap.read(path), rep)         # labels, segments, period, phase
    print([(s.motion, s.start, s.end, s.period) for s in res.segments])
    phi, mask, _ = sg.human_link_postures(mocap.read(path))   # or call the jitted core directly
    out = jax.jit(sg.segment_arrays)(phi, mask, rep)          # usable under jit / vmap
    motions = [rep.module_motions[i] if i >= 0 else None for i in out.label.tolist()]  # per frame
    # ---
    assert [s.motion for s in res.segments][:2] == ["stand", "wave_right"]
    assert np.mean(np.asarray(motions, dtype=object) == res.label) > 0.9  # same frames (30 Hz)
    doc = res.to_json()
    assert set(doc) == {"frames", "segments", "repertoire", "motion_of"}
    assert out.label.shape == phi.shape[:1]
    labels = np.asarray(out.label)
    assert rep.names[labels[20]] == "stand"
    # two recordings padded to one length, under an outer jit(vmap(...))
    demo2 = dm.demonstrate([dm.Segment("walk", 6.0)], seed=5)
    phi2, mask2, _ = sg.human_link_postures(demo_recording(demo2))
    n = sg.bucket_length(max(len(phi), len(phi2)))
    p1, m1 = sg.pad_to(phi, mask, n)
    p2, m2 = sg.pad_to(phi2, mask2, n)
    batched = jax.jit(jax.vmap(lambda p, m: sg.segment_arrays(p, m, rep)))(
        jnp.stack([p1, p2]), jnp.stack([m1, m2]))
    b_lab = np.asarray(batched.label)
    np.testing.assert_array_equal(b_lab[0, : len(phi)],
                                  np.asarray(sg.segment_arrays(p1, m1, rep).label)[: len(phi)])
    walk = rep.names.index("walk")
    assert np.mean(b_lab[1, : len(phi2)] == walk) > 0.95
    assert np.all(b_lab[1, len(phi2):] == -1)  # padding gets no label


def test_cli_json_shape_and_out_dir(rep, tmp_path, capsys):
    a = tmp_path / "a.csv"
    b = tmp_path / "b.csv"
    dm.write(a, dm.demonstrate(dm.default_script()[:2], seed=6))
    dm.write(b, dm.demonstrate([dm.Segment("walk", 5.0)], seed=7))
    out = tmp_path / "out.json"
    assert cli.main(["segment", str(a), "--json", str(out), "--plot", str(tmp_path / "p.png")]) == 0
    doc = json.loads(out.read_text())
    assert set(doc) == {"frames", "segments", "repertoire", "motion_of"}
    assert set(doc["frames"][0]) == {"time", "label", "similarity"}
    assert set(doc["segments"][0]) == {"motion", "start", "end", "similarity", "period", "phase",
                                       "module", "period_source"}
    assert doc["repertoire"] == list(rep.names)
    assert doc["motion_of"]["wave_right_sweep"] == "wave_right"
    assert doc["segments"][0]["motion"] == "stand" and doc["segments"][0]["period"] is None
    assert (tmp_path / "p.png").stat().st_size > 10_000
    capsys.readouterr()
    d = tmp_path / "dir"
    assert cli.main(["segment", str(a), str(b), "--out-dir", str(d), "--json", str(out)]) == 0
    err = capsys.readouterr().err
    assert "[2/2]" in err
    assert sorted(p.name for p in d.iterdir()) == ["a.json", "b.json"]
    many = json.loads(out.read_text())
    assert [m["file"] for m in many] == [str(a), str(b)]
    bdoc = json.loads((d / "b.json").read_text())
    assert {s["motion"] for s in bdoc["segments"]} == {"walk"}
    assert bdoc["segments"][0]["period"] == pytest.approx(1.1, rel=0.1)
    assert bdoc["segments"][0]["period_source"] == "autocorrelation"
    assert bdoc["segments"][0]["module"] == "walk"


HEADER = "time," + ",".join(f"{j}_{a}" for j in __import__("mjx_imitation").skeleton.JOINT_NAMES
                            for a in "xyz")


def _native_rows(n, rate=30.0):
    demo = dm.demonstrate([dm.Segment("stand", n / rate + 0.1)], seed=0)
    return [",".join([f"{demo.time[i]:.4f}"] + [f"{v:.4f}" for v in demo.joints[i].ravel()])
            for i in range(n)]


@pytest.mark.parametrize(
    "name, make, expect",
    [
        ("trunc.csv", lambda r: [HEADER] + r[:5] + [r[5][: len(r[5]) // 2]] + r[6:], ":7: expected"),
        ("cols.txt", lambda r: ["1 " + " ".join(["0.5"] * 59)], ":1: expected 61 numbers"),
        ("text.csv", lambda r: [HEADER] + r[:3] + [r[3].split(",", 1)[0] + ",abc," +
                                                   r[3].split(",", 2)[2]] + r[4:],
         ":5: expected a number"),
        ("empty.csv", lambda r: [], "empty"),
        ("zeros.csv", lambda r: [HEADER] + ["0.0," + ",".join(["0"] * 48)] * 5, "no tracked frame"),
        ("short.csv", lambda r: [HEADER] + r[:12], "too short"),
    ],
)
def test_bad_input_exit_2(rep, tmp_path, capsys, name, make, expect):
    path = tmp_path / name
    path.write_text("\n".join(make(_native_rows(60))) + "\n")
    fmt = {"cols.txt": ["--format", "utkinect"], "empty.csv": []}.get(name, ["--format", "native"])
    rc = cli.main(["segment", str(path), *fmt])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("error: ") and err.count("\n") == 1, err
    assert str(path) in err and expect in err, err
    assert "Traceback" not in err


def test_too_short_recording_raises(rep):
    demo = dm.demonstrate([dm.Segment("stand", 0.5)], seed=0)
    with pytest.raises(RecordingTooShortError, match="too short"):
        sg.segment_recording(demo_recording(demo, "short.csv"), rep)


@pytest.mark.skipif(not (MOCAP_DIR / "utkinect" / "joints" / "joints_s01_e01.txt").exists(),
                    reason="shared mocap data not present")
def test_real_utkinect_walk(rep):
    rec = mocap.read(MOCAP_DIR / "utkinect" / "joints" / "joints_s01_e01.txt")
    res = sg.segment_recording(rec, rep)
    sel = (res.source_frame >= 252) & (res.source_frame <= 390)  # labels.csv: walk 252-390
    assert sel.sum() > 20
    assert np.mean(res.label[sel] == "walk") >= 0.8


def _real(rel):
    return pytest.mark.skipif(not (MOCAP_DIR / rel).exists(),
                              reason="shared mocap data not present")


@_real("msr_action3d/a02_s03_e01_skeleton3D.txt")
def test_real_horizontal_arm_wave_is_a_wave_by_its_sweep_style(rep):
    """MSR Action3D a02 "horizontal arm wave" (right arm swept side to side in front): labelled
    wave_right through the wave_right_sweep module; mirrored, wave_left."""
    rec = mocap.read(MOCAP_DIR / "msr_action3d" / "a02_s03_e01_skeleton3D.txt")
    res = sg.segment_recording(rec, rep)
    assert np.mean(res.label == "wave_right") >= 0.8
    assert "wave_right_sweep" in set(res.module)
    assert all(s.module in rep.names and rep.module_motions[rep.names.index(s.module)] == s.motion
               for s in res.segments)
    mir = sg.segment_recording(rec.mirrored(), rep)
    assert np.mean(mir.label == "wave_left") >= 0.8


@_real("bvh/dataset-2_wave-right-hand_feminine_001.bvh")
def test_real_wave_from_the_wrist_is_a_wave(rep):
    """Bandai Namco wave-right-hand (feminine): the forearm is held up and the hand waves from
    the wrist, which no link sees (still_margin keeps the wave's pose)."""
    rec = mocap.read(MOCAP_DIR / "bvh" / "dataset-2_wave-right-hand_feminine_001.bvh")
    res = sg.segment_recording(rec, rep)
    sel = (res.source_frame >= 10) & (res.source_frame <= 204)  # extra_labels.csv
    assert np.mean(res.label[sel] == "wave_right") >= 0.8


@_real("bvh/dataset-2_walk_active_001.bvh")
def test_real_walk_with_big_arm_swing_is_a_walk(rep):
    """A walk whose arms swing far more than the robot's (activity_scales): still a walk, not an
    arm sweep."""
    res = sg.segment_recording(mocap.read(MOCAP_DIR / "bvh" / "dataset-2_walk_active_001.bvh"), rep)
    assert np.mean(res.label == "walk") >= 0.9
