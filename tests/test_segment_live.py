"""The streaming segmenter (mjx_imitation/segmentation/live.py) and ``segment FILE --live``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import MOCAP_DIR
from mjx_imitation import cli, mocap, segmentation as sg
from mjx_imitation.errors import ConfigError, UsageError
from mjx_imitation.segmentation import live as lv

WALK = MOCAP_DIR / "bvh" / "dataset-2_walk_normal_001.bvh"  # 9 s, 30 Hz, one walk
needs_data = pytest.mark.skipif(not WALK.exists(), reason="shared mocap data not present")


@pytest.fixture(scope="module")
def walk_replay(rep):
    rec = mocap.read(WALK)
    return rec, lv.replay(rec, rep), sg.segment_recording(rec, rep)


@needs_data
def test_live_agrees_with_offline_on_a_real_recording(walk_replay, rep):
    rec, live, offline = walk_replay
    assert [x.frame for x in live.labels] == list(range(len(offline.analysis["time"])))
    np.testing.assert_allclose([x.time for x in live.labels], offline.analysis["time"], atol=1e-9)
    agree, n = lv.agreement(live, offline, rep)
    assert n == len(live.labels) - sg.SegmentationConfig().window_frames
    assert agree >= 0.95
    # after the first window a steady walk is labelled walk live, as offline
    assert {x.label for x in live.labels[60:]} == {"walk"}


@needs_data
def test_every_label_is_decided_at_its_deadline(walk_replay):
    rec, live, _ = walk_replay
    end = float(rec.time[-1])
    late = [x.decided_at - x.time for x in live.labels if x.decided_at < end]
    # blocks of hop (9) frames are decided at their first frame's deadline: 0.35 s .. 0.35 - 8/30
    assert max(late) == pytest.approx(lv.LATENCY_S, abs=1e-9)
    assert min(late) == pytest.approx(lv.LATENCY_S - 8 / 30, abs=1e-9)
    # the frames whose deadline is past the stream's end are decided at its end
    tail = [x for x in live.labels if x.decided_at >= end]
    assert tail and all(x.decided_at == end and x.time + lv.LATENCY_S > end - 1e-9 for x in tail)
    assert all(0 <= x.compute_s < 0.5 for x in live.labels)
    assert live.max_latency_s <= 0.5
    assert live.max_latency_s == max(x.decided_at - x.time + x.compute_s for x in live.labels)


def _stream(n, rate=30.0, seed=0):
    """A standing skeleton with small noise: n frames at ``rate`` Hz (time s, joints [n, 16, 3])."""
    from mjx_imitation import demonstrator as dm

    demo = dm.demonstrate([dm.Segment("stand", n / rate + 1.0)], seed=seed)
    t = np.arange(n) / rate
    idx = np.clip(np.searchsorted(demo.time, t), 0, len(demo.time) - 1)
    return t, demo.joints[idx]


def test_work_per_frame_is_one_fixed_shape_call(rep):
    seg = lv.LiveSegmenter(rep)  # compiles its step (or finds it compiled)
    step = lv.step_program
    compiled = step._cache_size()
    for n in (40, 200):  # a short and a longer stream: the same compiled step, one call per hop
        seg = lv.LiveSegmenter(rep)
        t, joints = _stream(n)
        out = [x for tt, j in zip(t, joints) for x in seg.push(tt, j)] + seg.finish()
        assert [x.frame for x in out] == list(range(n))
        assert seg.steps == -(-n // seg.config.hop_frames)
        assert step._cache_size() == compiled >= 1  # nothing new compiled
    assert seg.frames == 81 + 9 + 79  # whole hops of context before, a block, context after


def test_sparse_frames_are_still_decided_on_time(rep):
    # 10 Hz source frames: each analysis frame is labelled 0.35 s after its time, with the frames
    # that have arrived by then, not when the next source frame comes
    t, joints = _stream(90, rate=10.0)
    seg = lv.LiveSegmenter(rep)
    out = []
    for tt, j in zip(t, joints):
        batch = seg.push(tt, j)
        assert all(x.decided_at <= tt + 1e-9 for x in batch)
        out += batch
    out += seg.finish()
    assert len(out) == 1 + int(round(t[-1] * 30))
    assert all(x.decided_at - x.time <= lv.LATENCY_S + 1e-9 for x in out)
    assert {x.label for x in out[60:]} == {"stand"}


def test_bad_input_is_refused_in_one_line(rep):
    with pytest.raises(ConfigError, match=r"^live latency must be a number of seconds in \[0, 2\.63\], got 3$"):
        lv.LiveSegmenter(rep, latency_s=3)
    seg = lv.LiveSegmenter(rep)
    with pytest.raises(UsageError, match=r"^live frame: joints must have shape \(16, 3\), got \(15, 3\)$"):
        seg.push(0.0, np.zeros((15, 3)))
    seg.push(1.0, np.zeros((16, 3)))
    with pytest.raises(UsageError, match=r"^live frame: time 1 s does not follow the previous frame's 1 s$"):
        seg.push(1.0, np.zeros((16, 3)))


def test_cli_live_refuses_what_it_cannot_do(tmp_path, capsys):
    assert cli.main(["segment", str(WALK), str(WALK), "--live"]) == 2
    assert capsys.readouterr().err.strip() == "error: --live replays one recording, got 2"
    assert cli.main(["segment", str(WALK), "--realtime"]) == 2
    assert capsys.readouterr().err.strip() == "error: --latency and --realtime need --live"
    assert cli.main(["segment", str(WALK), "--live", "--plot", str(tmp_path / "a.png")]) == 2
    assert capsys.readouterr().err.strip() == "error: --live does not take --plot"


@needs_data
def test_cli_live_prints_changes_and_writes_the_summary(tmp_path, capsys):
    out = tmp_path / "live.json"
    assert cli.main(["segment", str(WALK), "--live", "--json", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    doc = json.loads(out.read_text())
    live = doc["live"]
    assert doc["file"] == str(WALK)
    assert set(live) >= {"max_latency_s", "mean_latency_s", "agreement_with_offline"}
    assert live["max_latency_s"] <= 0.5 and live["agreement_with_offline"] >= 0.95
    assert len(lines) == len(live["changes"]) + 1  # one line per change, then the summary
    assert lines[-1].startswith(f"live: {live['frames']} frames, max latency ")
    first = live["changes"][0]
    assert lines[0] == (f"{first['time']:9.3f} s  {first['label'] or '(no vote)':<11}  decided at "
                        f"{first['decided_at']:.3f} s, latency {first['latency_s']:.3f} s")
    assert live["changes"][-1]["label"] == "walk"
