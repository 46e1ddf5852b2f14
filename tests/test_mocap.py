"""Mocap readers: real files of every dataset, BVH forward kinematics, native round trip,
format detection, resampling, mirroring and the exact messages for bad input."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import MOCAP_DIR
from mjx_imitation import mocap
from mjx_imitation.errors import ConfigError, InputFileError
from mjx_imitation.mocap import bvh, recording
from mjx_imitation.skeleton import JOINT_INDEX, JOINT_NAMES

needs_data = pytest.mark.skipif(not MOCAP_DIR.is_dir(),
                                reason=f"mocap data not found at {MOCAP_DIR}")

UTK = "utkinect/joints/joints_s01_e01.txt"
MSR = "msr_action3d/a01_s01_e01_skeleton3D.txt"  # right-hand high wave, facing the sensor
MSRC = "msrc12/P1_1_7_p21.csv"
NTU = "ntu/S002C001P003R001A003.skeleton"
NTU2 = "ntu/S001C003P008R002A058.skeleton"  # two bodies
BANDAI = "bvh/dataset-2_wave-right-hand_normal_001.bvh"
CMU = "bvh/131_01.bvh"


def J(name):
    return JOINT_INDEX[name]


def check_body(rec: mocap.Recording):
    """Plausible human in metres, z up, and LEFT joints on the person's left."""
    j = rec.joints
    assert j.shape == (len(rec), 16, 3) and rec.confidence.shape == (len(rec), 16)
    assert rec.source_frame.shape == rec.time.shape == (len(rec),)
    assert np.all(np.diff(rec.time) > 0)
    assert np.all(np.isfinite(j))
    # Ankle-to-head joint height; the body is ~0.2 m taller (head top, ankle above the floor),
    # so body height 1.2-2.2 m <=> joint height 1.0-2.0 m.
    ankle = np.minimum(j[:, J("ANKLE_LEFT"), 2], j[:, J("ANKLE_RIGHT"), 2])
    height = np.percentile(j[:, J("HEAD"), 2] - ankle, 90)
    assert 1.0 < height < 2.0, height
    hip_w = np.median(np.linalg.norm(j[:, J("HIP_LEFT")] - j[:, J("HIP_RIGHT")], axis=-1))
    assert 0.08 < hip_w < 0.45, hip_w
    assert np.mean(j[:, J("HEAD"), 2] > j[:, J("HIP_CENTER"), 2]) > 0.95
    assert np.mean(j[:, J("SHOULDER_CENTER"), 2] > j[:, J("HIP_CENTER"), 2]) > 0.95
    assert np.mean(j[:, J("KNEE_LEFT"), 2] < j[:, J("HIP_LEFT"), 2]) > 0.95


def facing_fraction(rec, forward):
    """Fraction of frames where the hip frame's +y (z x (HIP_LEFT -> HIP_RIGHT)) agrees with an
    independent forward direction [T, 3]: if LEFT were swapped with RIGHT it would be ~0."""
    _, rot = recording.robot_frame_np(rec.joints)
    return float(np.mean(np.einsum("ti,ti->t", rot[:, 1], forward) > 0))


def facing_camera(rec):
    """Kinect-style files: the person faces the sensor, which is at the world origin."""
    origin, _ = recording.robot_frame_np(rec.joints)
    return facing_fraction(rec, -origin)


# ------------------------------------------------------------------------------------------
# Real files
# ------------------------------------------------------------------------------------------


@needs_data
def test_utkinect_real_file():
    rec = mocap.read(MOCAP_DIR / UTK, "utkinect")
    raw = np.loadtxt(MOCAP_DIR / UTK)
    frames, first = np.unique(raw[:, 0], return_index=True)
    assert len(rec) == len(frames) == 545  # 560 lines, 15 repeated frame numbers dropped
    np.testing.assert_array_equal(rec.source_frame, frames.astype(int))
    np.testing.assert_allclose(rec.time, frames / 30.0)  # own clock, not shifted
    assert rec.time[0] == pytest.approx(190 / 30)
    # The repeat keeps the first line; camera (x, y, z) -> world (x, -z, y).
    cam = raw[first[0], 1:].reshape(20, 3)[0]  # HIP_CENTER of the first line
    np.testing.assert_allclose(rec.joints[0, J("HIP_CENTER")], [cam[0], -cam[2], cam[1]])
    assert rec.metadata["dropped_repeated"] == 15
    assert np.all(rec.confidence == 1.0)
    check_body(rec)
    assert facing_camera(rec) > 0.9
    # Label ranges are in frame numbers (column 1): walk 252..390 of labels.csv.
    walk = rec.between_source_frames(252, 390)
    assert walk.source_frame.min() >= 252 and walk.source_frame.max() <= 390 and len(walk) > 20


@needs_data
def test_msr3d_real_file_and_right_hand_wave():
    rec = mocap.read(MOCAP_DIR / MSR, "msr3d")
    raw = np.loadtxt(MOCAP_DIR / MSR).reshape(-1, 20, 4)
    assert len(rec) == raw.shape[0] == 54
    np.testing.assert_allclose(rec.time, np.arange(54) / 15.0)
    np.testing.assert_array_equal(rec.source_frame, np.arange(54))
    # confidence is the file's 4th column (HIP_CENTER is joint 6 there)
    np.testing.assert_allclose(rec.confidence[:, J("HIP_CENTER")], raw[:, 6, 3])
    check_body(rec)
    assert facing_camera(rec) > 0.9
    # a01 is a right-hand wave: WRIST_RIGHT moves, WRIST_LEFT stays.
    spread = lambda n: rec.joints[:, J(n)].std(axis=0).sum()  # noqa: E731
    assert spread("WRIST_RIGHT") > 4 * spread("WRIST_LEFT")
    # ... and the right wrist is raised above the right shoulder (z up), the left one is not
    up = lambda n, s: np.mean(rec.joints[:, J(n), 2] > rec.joints[:, J(s), 2])  # noqa: E731
    assert up("WRIST_RIGHT", "SHOULDER_RIGHT") > 0.2 and up("WRIST_LEFT", "SHOULDER_LEFT") == 0


@needs_data
def test_msrc12_real_file():
    rec = mocap.read(MOCAP_DIR / MSRC, "msrc12")
    raw = np.loadtxt(MOCAP_DIR / MSRC)
    nonzero = np.flatnonzero(np.any(raw[:, 1:] != 0, axis=1))
    assert len(rec) == len(nonzero) == 1009  # 21 leading all-zero rows dropped
    np.testing.assert_array_equal(rec.source_frame, nonzero)  # row index counting zero rows
    np.testing.assert_allclose(rec.time, raw[nonzero, 0] / 1e6)  # microseconds
    assert 1 / np.median(np.diff(rec.time)) == pytest.approx(30.17, abs=0.05)
    assert rec.metadata["dropped_untracked"] == 21
    check_body(rec)
    assert facing_camera(rec) > 0.95


@needs_data
def test_ntu_real_files():
    rec = mocap.read(MOCAP_DIR / NTU, "ntu")
    assert len(rec) == 100
    np.testing.assert_allclose(rec.time, np.arange(100) / 30.0)
    assert set(np.unique(rec.confidence)) <= {0.0, 0.5, 1.0}
    assert np.mean(rec.confidence == 1.0) > 0.9
    check_body(rec)
    assert facing_camera(rec) > 0.95
    # First joint line of frame 0: SpineBase (HIP_CENTER), camera frame -> z up.
    lines = (MOCAP_DIR / NTU).read_text().splitlines()
    x, y, z = map(float, lines[4].split()[:3])
    np.testing.assert_allclose(rec.joints[0, J("HIP_CENTER")], [x, -z, y])
    two = mocap.read(MOCAP_DIR / NTU2)
    assert len(two.metadata["bodies"]) == 2 and len(two) == 70
    other = mocap.read(MOCAP_DIR / NTU2, body=1)
    assert other.metadata["body_id"] != two.metadata["body_id"]
    assert not np.allclose(other.joints, two.joints)


@needs_data
@pytest.mark.parametrize("name,unit,rate", [(BANDAI, "cm", 30.0), (CMU, "cmu", 120.0)])
def test_bvh_real_files(name, unit, rate):
    rec = mocap.read(MOCAP_DIR / name)
    assert rec.format == "bvh" and rec.metadata["units"] == unit
    assert rec.rate_hz == pytest.approx(rate, rel=1e-4)
    assert rec.time[0] == 0.0 and rec.source_frame[0] == 0
    check_body(rec)
    # Independent forward direction: the toes point forward (heel -> toe), y-up -> z-up.
    b = bvh.parse(MOCAP_DIR / name)
    pos = np.einsum("ij,tkj->tki", recording.up_rotation("y"), b.world_positions())
    toe, ankle = (
        (("Toes_L", "Toes_R"), ("Foot_L", "Foot_R"))
        if "Toes_L" in b.names
        else (("LeftToe", "RightToe"), ("LeftAnkle", "RightAnkle"))
    )
    fwd = sum(
        pos[:, b.names.index(t)] - pos[:, b.names.index(a)] for t, a in zip(toe, ankle, strict=True)
    )
    assert facing_fraction(rec, fwd) > 0.95


@needs_data
def test_bandai_right_hand_wave_is_right():
    rec = mocap.read(MOCAP_DIR / BANDAI)
    above = lambda n: np.mean(rec.joints[:, J(n), 2] > rec.joints[:, J("HEAD"), 2])  # noqa: E731
    assert above("WRIST_RIGHT") > 0.3 and above("WRIST_LEFT") == 0.0


@needs_data
def test_read_whole_dataset_quickly():
    import time

    files = [p for p in MOCAP_DIR.glob("*/**/*")
             if p.suffix in (".txt", ".csv", ".skeleton", ".bvh")]
    files = [p for p in files if not p.name.startswith(("actionLabel", "MSRC_12"))]
    t0 = time.perf_counter()
    recs = [mocap.read(p) for p in files]
    assert time.perf_counter() - t0 < 10.0
    assert len(recs) >= 100 and all(len(r) > 10 for r in recs)


# ------------------------------------------------------------------------------------------
# BVH forward kinematics against analytic values
# ------------------------------------------------------------------------------------------

# The 16 Kinect names (the 'kinect' default name scheme), a different channel order per joint,
# position channels on a non-root joint, one joint with a single channel and one with none.
TEST_BVH = """HIERARCHY
ROOT HIP_CENTER
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT SPINE
  {
    OFFSET 0 10 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT SHOULDER_CENTER
    {
      OFFSET 0 20 0
      CHANNELS 3 Yrotation Zrotation Xrotation
      JOINT HEAD
      {
        OFFSET 0 10 0
        CHANNELS 3 Zrotation Yrotation Xrotation
        End Site
        {
          OFFSET 0 5 0
        }
      }
      JOINT SHOULDER_LEFT
      {
        OFFSET 15 0 0
        CHANNELS 3 Xrotation Zrotation Yrotation
        JOINT ELBOW_LEFT
        {
          OFFSET 25 0 0
          CHANNELS 1 Zrotation
          JOINT WRIST_LEFT
          {
            OFFSET 20 0 0
            CHANNELS 0
            End Site
            {
              OFFSET 5 0 0
            }
          }
        }
      }
      JOINT SHOULDER_RIGHT
      {
        OFFSET -15 0 0
        CHANNELS 3 Yrotation Xrotation Zrotation
        JOINT ELBOW_RIGHT
        {
          OFFSET -25 0 0
          CHANNELS 3 Zrotation Xrotation Yrotation
          JOINT WRIST_RIGHT
          {
            OFFSET -20 0 0
            CHANNELS 3 Xrotation Yrotation Zrotation
            End Site
            {
              OFFSET -5 0 0
            }
          }
        }
      }
    }
  }
  JOINT HIP_LEFT
  {
    OFFSET 10 -5 0
    CHANNELS 6 Yrotation Xposition Zrotation Yposition Xrotation Zposition
    JOINT KNEE_LEFT
    {
      OFFSET 0 -40 0
      CHANNELS 3 Xrotation Yrotation Zrotation
      JOINT ANKLE_LEFT
      {
        OFFSET 0 -40 0
        CHANNELS 3 Xrotation Yrotation Zrotation
        End Site
        {
          OFFSET 0 -5 10
        }
      }
    }
  }
  JOINT HIP_RIGHT
  {
    OFFSET -10 -5 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    JOINT KNEE_RIGHT
    {
      OFFSET 0 -40 0
      CHANNELS 3 Yrotation Zrotation Xrotation
      JOINT ANKLE_RIGHT
      {
        OFFSET 0 -40 0
        CHANNELS 3 Zrotation Xrotation Yrotation
      }
    }
  }
}
MOTION
Frames: {nframes}
Frame Time: 0.04
"""
# columns: root 6, SPINE 3, SC 3, HEAD 3, SL 3, EL 1, WL 0, SR 3, ER 3, WR 3, HL 6, KL 3, AL 3,
# HR 3, KR 3, AR 3 = 49
NCH = 49
COL = {"root": 0, "EL": 18, "HL": 28}


def _bvh_text(frames: np.ndarray) -> str:
    body = "\n".join(" ".join(f"{v:.10g}" for v in row) for row in frames)
    return TEST_BVH.replace("{nframes}", str(len(frames))) + body + "\n"


def test_bvh_forward_kinematics_analytic(tmp_path):
    f0 = np.zeros(NCH)
    f0[0:3] = [1, 2, 3]  # root position
    f0[COL["HL"] + 1], f0[COL["HL"] + 3], f0[COL["HL"] + 5] = 10, -5, 0  # = HIP_LEFT offset
    f1 = f0.copy()
    f1[3] = 90  # root Zrotation (first rotation channel of the root)
    f1[COL["EL"]] = 90  # ELBOW_LEFT Zrotation
    f1[COL["HL"] + 1], f1[COL["HL"] + 3], f1[COL["HL"] + 5] = 12, -6, 2  # HIP_LEFT positions
    path = tmp_path / "analytic.bvh"
    path.write_text(_bvh_text(np.stack([f0, f1])))
    rec = mocap.read(path, up_axis="z", bvh_scale=1.0)
    assert rec.metadata["name_scheme"] == "kinect"
    np.testing.assert_allclose(rec.time, [0.0, 0.04])
    p0, p1 = rec.joints
    # Frame 0: rest pose, offsets add up from the root at (1, 2, 3).
    np.testing.assert_allclose(p0[J("SPINE")], [1, 12, 3])
    np.testing.assert_allclose(p0[J("HEAD")], [1, 42, 3])
    np.testing.assert_allclose(p0[J("WRIST_LEFT")], [61, 32, 3])
    np.testing.assert_allclose(p0[J("WRIST_RIGHT")], [-59, 32, 3])
    np.testing.assert_allclose(p0[J("ANKLE_LEFT")], [11, -83, 3])
    # Frame 1: the root turns 90 deg about z: (x, y, z) -> (-y, x, z) for everything below it.
    np.testing.assert_allclose(p1[J("SPINE")], [-9, 2, 3], atol=1e-9)
    np.testing.assert_allclose(p1[J("SHOULDER_CENTER")], [-29, 2, 3], atol=1e-9)
    np.testing.assert_allclose(p1[J("SHOULDER_LEFT")], [-29, 17, 3], atol=1e-9)
    np.testing.assert_allclose(p1[J("ELBOW_LEFT")], [-29, 42, 3], atol=1e-9)
    # the elbow's own 90 deg about z turns the forearm once more: (20, 0, 0) -> (-20, 0, 0)
    np.testing.assert_allclose(p1[J("WRIST_LEFT")], [-49, 42, 3], atol=1e-9)
    # position channels replace the offset: HIP_LEFT at root + Rz90 (12, -6, 2)
    np.testing.assert_allclose(p1[J("HIP_LEFT")], [7, 14, 5], atol=1e-9)
    np.testing.assert_allclose(p1[J("KNEE_LEFT")], [47, 14, 5], atol=1e-9)
    # Default axes/units: y up -> z up is (x, y, z) -> (x, -z, y); cm -> m.
    rec_m = mocap.read(path, bvh_scale="cm")
    np.testing.assert_allclose(rec_m.joints[0, J("HEAD")], [0.01, -0.03, 0.42], atol=1e-12)


def _rot(axis, deg):
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return {
        "X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def test_bvh_forward_kinematics_random_against_reference(tmp_path):
    """Random angles in every channel; a plain per-frame loop over the chain is the reference."""
    rng = np.random.default_rng(0)
    frames = rng.uniform(-180, 180, size=(5, NCH))
    frames[:, 0:3] = rng.uniform(-50, 50, size=(5, 3))
    frames[:, [COL["HL"] + 1, COL["HL"] + 3, COL["HL"] + 5]] = rng.uniform(-20, 20, size=(5, 3))
    path = tmp_path / "random.bvh"
    path.write_text(_bvh_text(frames))
    b = bvh.parse(path)
    np.testing.assert_allclose(b.motion, frames, rtol=1e-9)
    frames = b.motion  # exactly the numbers in the file
    got = mocap.read(path, up_axis="z", bvh_scale=1.0).joints
    for t in range(len(frames)):
        world_r, world_p = {}, {}
        for k, jt in enumerate(b.joints):
            r = np.eye(3)
            off = jt.offset.copy()
            for i, ch in enumerate(jt.channels):
                v = frames[t, jt.first_channel + i]
                if ch.endswith("rotation"):
                    r = r @ _rot(ch[0].upper(), v)  # intrinsic, in the listed order
                else:
                    off["xyz".index(ch[0])] = v
            if jt.parent < 0:
                world_p[k], world_r[k] = off, r
            else:
                world_p[k] = world_p[jt.parent] + world_r[jt.parent] @ off
                world_r[k] = world_r[jt.parent] @ r
        for name in JOINT_NAMES:
            np.testing.assert_allclose(got[t, J(name)], world_p[b.names.index(name)], atol=1e-9)
    # Same skeleton with renamed joints through a user name map.
    renamed = (
        path.read_text()
        .replace("ROOT HIP_CENTER", "ROOT pelvis")
        .replace("JOINT HEAD", "JOINT skull")
    )
    p2 = tmp_path / "renamed.bvh"
    p2.write_text(renamed)
    with pytest.raises(InputFileError, match="no BVH joint for HIP_CENTER, HEAD"):
        mocap.read(p2)
    again = mocap.read(
        p2, up_axis="z", bvh_scale=1.0, bvh_name_map={"pelvis": "HIP_CENTER", "skull": "HEAD"}
    )
    np.testing.assert_allclose(again.joints, got)


# ------------------------------------------------------------------------------------------
# Native format, detection, resampling, mirroring
# ------------------------------------------------------------------------------------------


def _synthetic(n=20):
    rng = np.random.default_rng(1)
    t = 10.0 + np.cumsum(rng.uniform(0.02, 0.05, size=n))
    base = np.zeros((16, 3))
    base[:, 2] = np.linspace(0.1, 1.6, 16)
    base[J("HIP_LEFT")] = [-0.1, 0, 0.9]
    base[J("HIP_RIGHT")] = [0.1, 0, 0.9]
    joints = base + 0.01 * rng.normal(size=(n, 16, 3))
    return t, joints


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_native_round_trip(tmp_path, suffix):
    t, joints = _synthetic()
    path = mocap.write_native(tmp_path / f"demo{suffix}", t, joints)
    rec = mocap.read(path)
    assert rec.format == "native" and mocap.detect_format(path) == "native"
    np.testing.assert_array_equal(rec.time, t)
    np.testing.assert_allclose(rec.joints, joints, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(rec.source_frame, np.arange(len(t)))
    # A y-up file: stored (x, y, z) becomes (x, -z, y).
    yup = mocap.write_native(tmp_path / f"yup{suffix}", t, joints, up="y")
    np.testing.assert_allclose(
        mocap.read(yup).joints,
        np.stack([joints[..., 0], -joints[..., 2], joints[..., 1]], -1),
        rtol=1e-9,
        atol=1e-12,
    )


def test_native_csv_layout(tmp_path):
    t, joints = _synthetic(3)
    path = mocap.write_native(tmp_path / "x.csv", t, joints, up="z")
    lines = path.read_text().splitlines()
    header = next(ln for ln in lines if not ln.startswith("#"))
    assert header.startswith("time,HIP_CENTER_x,HIP_CENTER_y,HIP_CENTER_z,SPINE_x,")
    assert header.endswith("ANKLE_RIGHT_z") and len(header.split(",")) == 49
    assert "# up: z" in lines


@needs_data
@pytest.mark.parametrize(
    "name,fmt",
    [
        (UTK, "utkinect"),
        (MSR, "msr3d"),
        (MSRC, "msrc12"),
        (NTU, "ntu"),
        (BANDAI, "bvh"),
        (CMU, "bvh"),
    ],
)
def test_auto_detection_real(tmp_path, name, fmt):
    assert mocap.detect_format(MOCAP_DIR / name) == fmt
    # by content, not extension: the same bytes under a misleading name
    odd = tmp_path / "recording.dat"
    odd.write_bytes((MOCAP_DIR / name).read_bytes())
    assert mocap.detect_format(odd) == fmt
    assert mocap.read(odd).format == fmt


@needs_data
def test_resample_keeps_source_map():
    rec = mocap.read(MOCAP_DIR / UTK)  # irregular (gaps of 2-6 frame numbers)
    rs = rec.resample(30.0)
    assert rs.time[0] == rec.time[0] and rs.time[-1] <= rec.time[-1] + 1e-9
    np.testing.assert_allclose(np.diff(rs.time), 1 / 30, atol=1e-9)
    assert set(rs.source_frame) <= set(rec.source_frame)
    rows = rs.metadata["resample_nearest_row"]
    np.testing.assert_array_equal(rs.source_frame, rec.source_frame[rows])
    np.testing.assert_array_equal(rs.source_time, rec.time[rows])
    assert np.all(np.abs(rs.source_time - rs.time) <= rs.metadata["max_source_gap_s"] / 2 + 1e-9)
    # Where a grid point falls on a source frame the joints are that frame's.
    on = np.flatnonzero(np.isclose(rs.time, rs.source_time, atol=1e-9))
    assert len(on) > 100
    np.testing.assert_allclose(rs.joints[on], rec.joints[rows[on]], atol=1e-9)
    # Linear interpolation midway between two frames.
    t, joints = _synthetic(2)
    lin = mocap.Recording("x", "native", np.array([0.0, 1.0]), joints, [0, 1], np.ones((2, 16)))
    half = lin.resample(2.0)
    np.testing.assert_allclose(half.joints[1], joints.mean(0))
    np.testing.assert_array_equal(half.source_frame, [0, 0, 1])


@needs_data
def test_mirror():
    rec = mocap.read(MOCAP_DIR / MSR)
    m = rec.mirrored()
    np.testing.assert_allclose(m.mirrored().joints, rec.joints, atol=1e-12)
    # The right-hand wave becomes a left-hand wave, and the hip frame stays put.
    spread = lambda r, n: r.joints[:, J(n)].std(axis=0).sum()  # noqa: E731
    assert spread(m, "WRIST_LEFT") > 4 * spread(m, "WRIST_RIGHT")
    o1, r1 = recording.robot_frame_np(rec.joints)
    o2, r2 = recording.robot_frame_np(m.joints)
    np.testing.assert_allclose(o1, o2, atol=1e-12)
    np.testing.assert_allclose(r1, r2, atol=1e-9)
    assert m.metadata["mirrored"] and not m.mirrored().metadata["mirrored"]


def test_up_rotation_is_proper():
    for up in ["x", "y", "z", "-x", "-y", "-z", [0.1, 0.95, -0.2]]:
        r = mocap.up_rotation(up)
        assert np.linalg.det(r) == pytest.approx(1.0)
        np.testing.assert_allclose(r @ recording._parse_up(up), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(mocap.up_rotation("y") @ [1, 2, 3], [1, -3, 2])


# ------------------------------------------------------------------------------------------
# Bad input: exact messages with file and line
# ------------------------------------------------------------------------------------------

UTK_LINE = "190 " + " ".join(["0.5"] * 60)
MSRC_LINE = "18971394048 " + " ".join(["0.5 0.5 0.5 1"] * 20)
NATIVE_HEADER = "time," + ",".join(f"{n}_{a}" for n in JOINT_NAMES for a in "xyz")


def _err(tmp_path, name, text, fmt="auto", **kw):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(InputFileError) as ei:
        mocap.read(p, fmt, **kw)
    return str(ei.value), p


@pytest.mark.parametrize(
    "fmt,name,text,line,msg",
    [
        (
            "utkinect",
            "a.txt",
            f"{UTK_LINE}\n{UTK_LINE}\n190 " + " ".join(["1"] * 39) + "\n",
            3,
            "expected 61 numbers (frame, 20 joints x 3), got 40",
        ),
        (
            "utkinect",
            "b.txt",
            f"{UTK_LINE}\n190 0 0 0 abc " + " ".join(["1"] * 56) + "\n",
            2,
            "expected a number in column 5 (SPINE x), got 'abc'",
        ),
        (
            "utkinect",
            "c.txt",
            f"{UTK_LINE}\n190.5 " + " ".join(["1"] * 60) + "\n",
            2,
            "expected a whole non-negative frame number in column 1, got 190.5",
        ),
        (
            "msrc12",
            "d.csv",
            f"{MSRC_LINE}\n{MSRC_LINE[:100]}\n",
            2,
            "expected 81 numbers (timestamp, 20 joints x 4), got 26",
        ),
        (
            "msrc12",
            "e.csv",
            MSRC_LINE.replace(" 1 ", " nan ", 1) + "\n",
            1,
            "expected a finite number in column 5 (HIP_CENTER w), got 'nan'",
        ),
        (
            "msr3d",
            "f.txt",
            "0.1 0.2 2.5 1\n" * 20 + "0.1 0.2 2.5\n",
            21,
            "expected 4 numbers (x y z confidence of one joint), got 3",
        ),
        (
            "msr3d",
            "g.txt",
            "0.1 0.2 2.5 1\n" * 27,
            27,
            "truncated frame: expected 20 joint lines per frame, frame 1 (0-based) has 7",
        ),
        (
            "ntu",
            "h.skeleton",
            "2\n1\n"
            + "1 0 1 1 1 1 0 0.1 0.1 2\n25\n"
            + "0.1 0.2 3 1 1 1 1 1 0 0 0 2\n" * 25
            + "1\n1 0 1 1 1 1 0 0.1 0.1 2\n25\n"
            + "0.1 0.2 3 1 1 1 1 1 0 0 0 2\n" * 10,
            42,
            "unexpected end of file: expected 12 numbers (one joint)",
        ),
        (
            "ntu",
            "i.skeleton",
            "1\n1\n" + "1 0 1 1 1 1 0 0.1 0.1 2\n24\n",
            4,
            "expected the joint count 25 (Kinect v2), got 24",
        ),
        (
            "ntu",
            "j.skeleton",
            "1\n1\n1 0 1 1 1 1 0 0.1 0.1 2\n25\n0.1 0.2 3 1 1\n",
            5,
            "expected 12 numbers (one joint: x y z depthX depthY colorX colorY orientationW "
            "orientationX orientationY orientationZ trackingState), got 5",
        ),
        (
            "native",
            "k.csv",
            "# up: z\ntime,x,y\n1,2,3\n",
            2,
            "expected the header 'time,HIP_CENTER_x,HIP_CENTER_y,...,ANKLE_RIGHT_z' (49 columns: "
            "time then the 16 joints x, y, z in JOINT_NAMES order), got 'time,x,y'",
        ),
        (
            "native",
            "l.csv",
            f"{NATIVE_HEADER}\n0," + ",".join(["1"] * 48) + "\n1,2\n",
            3,
            "expected 49 numbers (time, 16 joints x 3), got 2",
        ),
        (
            "native",
            "m.csv",
            f"{NATIVE_HEADER}\n0," + ",".join(["1"] * 47) + ",x\n",
            2,
            "expected a number in column 49 (ANKLE_RIGHT_z), got 'x'",
        ),
    ],
)
def test_bad_input_messages(tmp_path, fmt, name, text, line, msg):
    got, p = _err(tmp_path, name, text, fmt)
    assert got == f"{p}:{line}: {msg}"


def test_bad_bvh_messages(tmp_path):
    good = _bvh_text(np.zeros((3, NCH)))
    lines = good.splitlines()
    frames_line = lines.index("Frames: 3") + 1
    got, p = _err(tmp_path, "t.bvh", "\n".join(lines[:-1] + [" ".join(["0"] * 29)]) + "\n")
    assert got == f"{p}:{frames_line + 4}: expected 49 numbers (the channels of 16 joints), got 29"
    got, p = _err(tmp_path, "u.bvh", good.rsplit("\n", 2)[0] + "\n")
    assert got == f"{p}:{frames_line}: expected 3 frame lines (Frames: 3), got 2 (file truncated?)"
    bad = good.replace("CHANNELS 1 Zrotation", "CHANNELS 1 Wrotation")
    got, p = _err(tmp_path, "v.bvh", bad)
    ln = [x.strip() for x in bad.splitlines()].index("CHANNELS 1 Wrotation") + 1
    assert got == (
        f"{p}:{ln}: unknown channel 'Wrotation' of joint ELBOW_LEFT: expected "
        "Xposition, Yposition, Zposition, Xrotation, Yrotation or Zrotation"
    )
    got, p = _err(tmp_path, "w.bvh", good.replace("OFFSET 0 20 0", "OFFSET 0 twenty 0"), "bvh")
    assert got.endswith(": expected 3 numbers after OFFSET of joint SHOULDER_CENTER, got 'twenty'")
    got, p = _err(tmp_path, "x.bvh", good.replace("Frame Time: 0.04", "Frame Time: fast"))
    assert got == (
        f"{p}:{frames_line + 1}: expected 'Frame Time: <seconds>' with a positive number, "
        "got 'Frame Time: fast'"
    )


def test_empty_and_untracked_files(tmp_path):
    for fmt, what in [
        ("utkinect", "empty file: expected lines of 61 numbers (frame, 20 joints x 3)"),
        ("msrc12", "empty file: expected lines of 81 numbers (timestamp, 20 joints x 4)"),
        (
            "msr3d",
            "empty file: expected 20 lines of 4 numbers (x y z confidence of one joint) per frame",
        ),
        ("ntu", "empty file: expected the number of frames on line 1"),
        ("bvh", "empty file: expected 'HIERARCHY' on line 1"),
        ("native", "empty file: expected the header row 'time,HIP_CENTER_x,...'"),
        ("auto", "empty file: no content to detect the format from"),
    ]:
        got, p = _err(tmp_path, f"empty_{fmt}", "\n", fmt)
        assert got == f"{p}: {what}"
    zeros = "\n".join(["190 " + " ".join(["0"] * 60), "194 " + " ".join(["0"] * 60)]) + "\n"
    got, p = _err(tmp_path, "zeros.txt", zeros)
    assert (
        got
        == f"{p}: no tracked frame: all 2 frames are untracked (every joint at 0 or confidence 0)"
    )
    got, p = _err(tmp_path, "nobody.skeleton", "2\n0\n0\n", "ntu")
    assert got == f"{p}: no tracked frame: none of the 2 frames has a body"
    np.savez(tmp_path / "n.npz", time=np.zeros(3))
    with pytest.raises(InputFileError) as ei:
        mocap.read(tmp_path / "n.npz")
    assert str(ei.value) == (
        f"{tmp_path / 'n.npz'}: joints: missing array 'joints': expected "
        "arrays time[T] and joints[T,16,3]"
    )


def test_unknown_format_and_undetectable(tmp_path):
    p = tmp_path / "x.txt"
    p.write_text("hello world\n")
    with pytest.raises(ConfigError) as ei:
        mocap.read(p, "kinect")
    assert str(ei.value) == (
        "unknown mocap format 'kinect': expected one of auto, utkinect, "
        "msr3d, msrc12, ntu, bvh, native"
    )
    with pytest.raises(InputFileError) as ei:
        mocap.read(p)
    assert str(ei.value) == (
        f"{p}:1: cannot tell the mocap format from the content (first line: "
        "'hello world'); pass format= one of: utkinect, msr3d, msrc12, ntu, "
        "bvh, native"
    )
    with pytest.raises(InputFileError, match="cannot read the file"):
        mocap.read(tmp_path / "missing.txt", "utkinect")


def test_repeats_and_zero_frames_are_dropped(tmp_path):
    rows = [
        "10 " + " ".join(["0"] * 60),  # untracked
        "12 " + " ".join(["0.5"] * 60),
        "12 " + " ".join(["0.7"] * 60),  # repeated frame number: first kept
        "16 " + " ".join(["0.6"] * 57) + " 0 0 0",  # FOOT_RIGHT 0 (not one of the 16)
        "20 " + " ".join(["0.6"] * 54) + " 0 0 0 0.6 0.6 0.6",  # ANKLE_RIGHT exactly 0
    ]
    p = tmp_path / "r.txt"
    p.write_text("\n".join(rows) + "\n")
    rec = mocap.read(p)
    np.testing.assert_array_equal(rec.source_frame, [12, 16, 20])
    np.testing.assert_allclose(rec.joints[0, 0], [0.5, -0.5, 0.5])
    assert rec.confidence[2, J("ANKLE_RIGHT")] == 0.0 and rec.confidence[1].min() == 1.0
    assert rec.metadata["dropped_untracked"] == 1 and rec.metadata["dropped_repeated"] == 1
