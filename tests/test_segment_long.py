"""Long recordings in bounded memory (mjx_imitation.segmentation.windows) and the bounds of a
recording (mjx_imitation.mocap.limits): chunked segmentation labels as the one-piece pass, clock
gaps refused or split, spans, frame counts and NPZ sizes refused before allocation."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from conftest import MOCAP_DIR
from mjx_imitation import cli, demonstrator as dm, mocap, segmentation as sg
from mjx_imitation.errors import ClockGapError, RecordingLimitError
from mjx_imitation.mocap.limits import RecordingLimits
from mjx_imitation.mocap.recording import Recording
from mjx_imitation.segmentation import segments, unknown_rules, windows

UTK = MOCAP_DIR / "utkinect" / "joints" / "joints_s01_e01.txt"  # 114 s, walk, wave, other
SHORT = MOCAP_DIR / "msr_action3d" / "a02_s01_e01_skeleton3D.txt"  # a 3 s horizontal wave
needs_data = pytest.mark.skipif(not (UTK.exists() and SHORT.exists()),
                                reason="shared mocap data not present")


def tiled(rec: Recording, times: int) -> Recording:
    """``rec`` played ``times`` times end to end, its clock running on (one median step between
    copies), frames numbered 0..n-1."""
    step = float(np.median(np.diff(rec.time)))
    span = rec.time[-1] - rec.time[0] + step
    t = np.concatenate([rec.time + i * span for i in range(times)])
    n = len(t)
    return Recording(path=f"{rec.path} x{times}", format=rec.format, time=t,
                     joints=np.concatenate([rec.joints] * times), source_frame=np.arange(n),
                     confidence=np.ones((n, 16)))  # fmt: skip


def assert_same_labels(whole, chunked):
    """Labels and segments equal; the numbers equal to float32 rounding (XLA compiles the core for
    each chunk's shape, and a sum's last bit can differ)."""
    assert np.array_equal(whole.label, chunked.label)
    assert np.array_equal(whole.module, chunked.module)
    assert [(s.motion, s.module, s.start, s.end) for s in whole.segments] == \
        [(s.motion, s.module, s.start, s.end) for s in chunked.segments]
    for a, b in zip(whole.segments, chunked.segments):
        assert a.similarity == pytest.approx(b.similarity, abs=1e-5)
        assert (a.period is None) == (b.period is None) and (a.phase is None) == (b.phase is None)
        if a.period is not None:
            assert a.period == pytest.approx(b.period, rel=1e-5)
    np.testing.assert_allclose(whole.similarity, chunked.similarity, atol=1e-5)
    np.testing.assert_array_equal(whole.analysis["label"], chunked.analysis["label"])


def test_chunks_tile_the_recording_on_the_window_grid():
    cfg = sg.SegmentationConfig()
    ctx = windows.context_frames(cfg)
    assert ctx == 79  # 2 s windows, 3 s period windows, the smoothing's 5 frames
    step = 2 * cfg.hop_frames
    for t_len in (500, 2101, 6309, 25245, 1_000_000):
        for chunk in (400, 2048, 8192):
            plan, _ = windows._plan(t_len, cfg, chunk)
            keep = [(a, b) for _, _, a, b in plan]
            assert keep[0][0] == 0 and keep[-1][1] == t_len
            assert all(b0 == a1 for (_, b0), (a1, _) in zip(keep, keep[1:]))
            for i, (start, frames, a, b) in enumerate(plan):
                assert start % step == 0 and a < b
                assert start == 0 or a - start >= ctx  # a cut start: context before every kept frame
                if i < len(plan) - 1:
                    assert start + frames - b >= ctx and frames == chunk
    assert windows.chunk_count(1_000_000, cfg) == 125


@needs_data
@pytest.mark.parametrize("times, chunk", [(3, 2048), (1, 600)])
def test_windowed_labels_equal_the_one_piece_pass_on_a_real_recording(rep, times, chunk):
    """A real recording tiled (and alone): cut into chunks, the labels, segments and similarity
    are those of the whole recording segmented at once."""
    rec = tiled(mocap.read(UTK), times)
    whole = sg.segment_recording(rec, rep, chunk_frames=10**9)  # one piece
    chunked = sg.segment_recording(rec, rep, chunk_frames=chunk)
    assert windows.chunk_count(windows.grid_length(rec, 30), sg.SegmentationConfig(), chunk) > 3
    assert_same_labels(whole, chunked)
    assert len({s.motion for s in whole.segments}) >= 3


@needs_data
def test_windowed_pass_ends_as_the_padded_whole_recording(rep):
    """A few frames short of its length bucket (2048), the whole recording's last windows are
    clamped to the bucket's end: the last chunk is padded to end there too."""
    rec = mocap.read(UTK)
    rec = rec.take(rec.time <= rec.time[0] + (2048 - 20 - 1) / 30.0 + 1e-9)
    t_len = windows.grid_length(rec, 30)
    assert sg.bucket_length(t_len) == 2048 and 2048 - t_len < 74  # within its windows' reach
    plan, _ = windows._plan(t_len, sg.SegmentationConfig(), 600)
    assert plan[-1][0] + plan[-1][1] == 2048  # the last chunk ends where the bucket does
    assert_same_labels(sg.segment_recording(rec, rep, chunk_frames=10**9),
                       sg.segment_recording(rec, rep, chunk_frames=600))


@needs_data
def test_windowed_short_recording_is_one_chunk_with_the_same_labels(rep):
    rec = mocap.read(SHORT)
    assert windows.chunk_count(windows.grid_length(rec, 30), sg.SegmentationConfig(), 300) == 1
    assert_same_labels(sg.segment_recording(rec, rep), sg.segment_recording(rec, rep, chunk_frames=300))


@needs_data
def test_frame_measures_joined_give_the_whole_recording_rules(rep):
    """The unknown rules read per-frame measures that can be made chunk by chunk."""
    rec = mocap.read(UTK)
    phi, mask, res = sg.human_link_postures(rec)
    label = np.random.default_rng(0).integers(-2, len(rep.names), len(phi))
    whole = unknown_rules.recording_unknown(label, phi, res.joints, mask, rep, sg.SegmentationConfig())
    cuts = [0, 700, 701, 1500, len(phi)]
    parts = [unknown_rules.frame_measures(phi[a:b], res.joints[a:b], mask[a:b])
             for a, b in zip(cuts, cuts[1:])]
    joined = unknown_rules.measures_unknown(label, unknown_rules.join_measures(parts), mask, rep,
                                            sg.SegmentationConfig())
    assert np.array_equal(whole, joined) and whole.any()


def test_json_of_frame_arrays_is_json_dumps(rep):
    demo = dm.demonstrate([dm.Segment("walk", 3.0), dm.Segment("stand", 2.0)], seed=4)
    rec = Recording(path="d", format="native", time=demo.time, joints=demo.joints,
                    source_frame=np.arange(len(demo.time)), confidence=np.ones((len(demo.time), 16)))
    res = sg.segment_recording(rec, rep)
    doc = res.to_json()
    for obj in (doc, [dict(file="d", **doc), {"file": "e", "error": "no"}], {"d": doc}):
        lazy = json.loads(json.dumps(obj))  # the same structure, frames as lists
        assert segments.dumps(obj) == json.dumps(lazy, indent=2)
    lazy = [dict(file="d", **res.to_json(frames=False))]
    assert segments.dumps(lazy) == json.dumps([dict(file="d", **doc)], indent=2)


# ----------------------------------------------------------------------------------------------
# bounds of a recording


def _gap_recording(pause_s=3600.0):
    demo = dm.demonstrate([dm.Segment("walk", 4.0), dm.Segment("stand", 3.0),
                           dm.Segment("wave_right", 4.0)], seed=1)  # fmt: skip
    n = len(demo.time)
    t = demo.time.copy()
    t[n // 2:] += pause_s
    return t, demo.joints, n // 2


def test_clock_gap_is_refused_in_one_line_naming_its_time_and_length(tmp_path, capsys):
    t, j, cut = _gap_recording()
    path = tmp_path / "gap.csv"
    mocap.write_native(path, t, j)
    assert cli.main(["segment", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err
    assert err.startswith(f"error: {path}: the clock jumps by 3600.03 s after {t[cut - 1]:.6g} s")
    assert "--gaps split" in err
    with pytest.raises(ClockGapError):
        sg.segment_recording(mocap.read(path))
    # a longer allowed gap is masked frame by frame (no label), as a tracking gap
    res = sg.segment_recording(mocap.read(path), limits=RecordingLimits(max_clock_gap_s=7200))
    assert not res.pieces and set(res.label) - {""}


def test_split_at_gaps_segments_each_piece_on_its_own_clock(tmp_path, rep):
    t, j, cut = _gap_recording()
    path = tmp_path / "gap.npz"
    mocap.write_native(path, t, j)
    rec = mocap.read(path)
    res = sg.segment_recording(rec, rep, gaps="split")
    assert res.pieces == ((t[0], t[cut - 1]), (t[cut], t[-1]))
    first = sg.segment_recording(rec.take(slice(0, cut)), rep)
    second = sg.segment_recording(rec.take(slice(cut, len(t))), rep)
    assert res.segments == first.segments + second.segments
    assert np.array_equal(res.label, np.concatenate([first.label, second.label]))
    assert all(s.end <= t[cut - 1] or s.start >= t[cut] for s in res.segments)  # none spans it
    out = tmp_path / "out.json"
    assert cli.main(["segment", str(path), "--gaps", "split", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["pieces"] == [{"start": round(a, 6), "end": round(b, 6)} for a, b in res.pieces]
    assert [s["start"] for s in doc["segments"]] == [s.start for s in res.segments]
    assert len(doc["frames"]) == len(t)


def test_a_piece_too_short_gets_no_label(rep):
    t, j, cut = _gap_recording()
    keep = np.r_[0:cut, cut:cut + 5]  # five frames after the gap: too short
    rec = Recording(path="p", format="native", time=t[keep], joints=j[keep],
                    source_frame=np.arange(len(keep)), confidence=np.ones((len(keep), 16)))
    res = sg.segment_recording(rec, rep, gaps="split")
    assert list(res.label[cut:]) == [""] * 5 and len(res.pieces) == 2


def test_span_is_refused_before_resampling(monkeypatch, capsys, tmp_path):
    t = np.arange(4) * 50.0  # steps under the gap limit, 150 s
    j = np.tile(dm.demonstrate([dm.Segment("stand", 1.0)], seed=0).joints[:1], (4, 1, 1))
    path = tmp_path / "span.csv"
    mocap.write_native(path, t, j)
    monkeypatch.setattr(Recording, "resample", lambda *a: pytest.fail("resampled"))
    assert cli.main(["segment", str(path), "--max-span", "100"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"error: {path}: spans 150 s, over the 100 s a recording may span (max_span_s, segment "
        "--max-span)")
    with pytest.raises(RecordingLimitError, match="86400 s"):
        sg.segment_recording(Recording(path="h", format="native", time=np.arange(5) * 30_000.0,
                                       joints=np.tile(j[:1], (5, 1, 1)), source_frame=np.arange(5),
                                       confidence=np.ones((5, 16))),
                             limits=RecordingLimits(max_clock_gap_s=1e9))


def test_csv_over_max_frames_is_refused_at_the_first_row_past_it(tmp_path):
    demo = dm.demonstrate([dm.Segment("stand", 2.0)], seed=0)
    path = tmp_path / "r.csv"
    mocap.write_native(path, demo.time, demo.joints)
    n = len(demo.time)
    assert len(mocap.read(path, limits=RecordingLimits(max_frames=n))) == n
    with pytest.raises(RecordingLimitError, match=f"more than {n - 1} frames, over the {n - 1}"):
        mocap.read(path, limits=RecordingLimits(max_frames=n - 1))


def _npz_declaring(path, shape, data=b""):
    """An NPZ whose joints.npy header declares ``shape`` float64 (``data`` after it)."""
    import io

    def member(arr_header, payload):
        buf = io.BytesIO()
        np.lib.format.write_array_header_1_0(buf, arr_header)
        return buf.getvalue() + payload

    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("time.npy", member({"descr": "<f8", "fortran_order": False,
                                        "shape": (shape[0],)}, b""))
        zf.writestr("joints.npy", member({"descr": "<f8", "fortran_order": False, "shape": shape},
                                         data))


def test_npz_headers_are_checked_before_loading(tmp_path, monkeypatch):
    path = tmp_path / "huge.npz"
    _npz_declaring(path, (10**10, 16, 3))  # 3.5 TiB declared in a file of 300 bytes
    monkeypatch.setattr(np, "load", lambda *a, **k: pytest.fail("loaded"))
    with pytest.raises(RecordingLimitError, match=r"10000000000 frames, over the 2000000"):
        mocap.read(path)
    _npz_declaring(path, (1_000_000, 16, 3))  # within the frames, 384 MB declared in 300 bytes
    with pytest.raises(RecordingLimitError, match="times the file's"):
        mocap.read(path)
    _npz_declaring(path, (1_000_000, 16, 3))
    with pytest.raises(RecordingLimitError, match="over the 1000000 an NPZ may hold"):
        mocap.read(path, limits=RecordingLimits(npz_max_bytes=1_000_000))


def test_npz_that_decompresses_far_beyond_its_size_is_refused(tmp_path):
    path = tmp_path / "bomb.npz"
    t = np.arange(60_000) / 30.0
    np.savez_compressed(path, time=t, joints=np.zeros((60_000, 16, 3)))  # 23 MB in ~50 kB
    assert path.stat().st_size < 200_000
    with pytest.raises(RecordingLimitError, match=r"times the file's .* \(npz_max_ratio\)"):
        mocap.read(path)
    # a real recording's arrays, compressed: read as before
    demo = dm.demonstrate([dm.Segment("walk", 2.0)], seed=0)
    np.savez_compressed(tmp_path / "ok.npz", time=demo.time, joints=demo.joints)
    assert len(mocap.read(tmp_path / "ok.npz")) == len(demo.time)


def test_bound_options_are_checked(tmp_path, capsys):
    demo = dm.demonstrate([dm.Segment("stand", 2.0)], seed=0)
    path = tmp_path / "r.csv"
    mocap.write_native(path, demo.time, demo.joints)
    for args, message in ((["--max-gap", "nan"], "--max-gap must be a finite number > 0, got nan"),
                          (["--max-span", "0"], "--max-span must be > 0, got 0.0"),
                          (["--max-frames", "0"], "--max-frames must be >= 1, got 0")):
        assert cli.main(["segment", str(path), *args]) == 2
        assert capsys.readouterr().err.strip() == f"error: {message}"
