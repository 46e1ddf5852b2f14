"""``mjx-imitation segment`` on a batch: a refused file costs only itself."""

from __future__ import annotations

import json
import re

import pytest

from conftest import MOCAP_DIR
from mjx_imitation import cli, demonstrator as dm

SHORT = MOCAP_DIR / "msr_action3d" / "a11_s05_e02_skeleton3D.txt"  # 15 tracked frames, 0.93 s


def test_batch_goes_on_past_a_bad_file(tmp_path, capsys):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    dm.write(a, dm.demonstrate([dm.Segment("stand", 3.0)], seed=1))
    dm.write(b, dm.demonstrate([dm.Segment("walk", 4.0)], seed=2))
    bad = tmp_path / "bad.csv"  # a's rows with one value that is not a number
    lines = a.read_text().splitlines()
    row = next(i for i, line in enumerate(lines) if line[:1].isdigit()) + 5
    lines[row] = ",".join(["oops" if k == 3 else v for k, v in enumerate(lines[row].split(","))])
    bad.write_text("\n".join(lines) + "\n")
    missing = tmp_path / "missing.csv"
    files = [a, bad, missing, b] + ([SHORT] if SHORT.exists() else [])
    out_dir, out = tmp_path / "D", tmp_path / "all.json"
    rc = cli.main(["segment", *map(str, files), "--out-dir", str(out_dir), "--json", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    errors = [line for line in err.splitlines() if line.startswith("error: ")]
    assert len(errors) == 3, err  # one line per refused file, then the summary
    assert errors[0].startswith(f"error: {bad}:{row + 1}: expected a number"), errors[0]
    assert errors[1] == f"error: {missing}: no such file"
    assert errors[2].startswith(f"error: 2 of {len(files)} files refused")
    assert "Traceback" not in err
    written = sorted(p.name for p in out_dir.iterdir())
    short_json = [f"{SHORT.stem}.json"] if SHORT.exists() else []
    assert written == sorted(["a.json", "b.json"] + short_json)
    doc = json.loads(out.read_text())
    assert [d["file"] for d in doc] == [str(f) for f in files]
    assert doc[1]["error"] == errors[0][len("error: "):] and set(doc[1]) == {"file", "error"}
    assert {s["motion"] for s in doc[3]["segments"]} == {"walk"}
    if SHORT.exists():  # a clip shorter than one cycle is labelled, its period null
        short = json.loads((out_dir / f"{SHORT.stem}.json").read_text())
        assert short["segments"] and all(s["period"] is None for s in short["segments"])
        # a 0.93 s two-hand wave: unknown with the hands rule (docs/perf.md), labelled, no period
        assert {f["label"] for f in short["frames"]} == {"unknown"}


def test_batch_of_good_files_exits_0(tmp_path, capsys):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    dm.write(a, dm.demonstrate([dm.Segment("stand", 2.0)], seed=3))
    b.write_text(a.read_text())
    assert cli.main(["segment", str(a), str(b), "--by-file"]) == 0
    captured = capsys.readouterr()
    assert "error" not in captured.err
    lines = captured.err.splitlines()
    # one line per file with its time; an ETA while files are left (from the first file's time)
    assert re.fullmatch(rf"\[1/2\] {re.escape(str(a))}: 1 segment, \d+(\.\d)? s  ETA \S.*", lines[0]), lines
    assert re.fullmatch(rf"\[2/2\] {re.escape(str(b))}: 1 segment, \d+(\.\d)? s", lines[1]), lines
    assert list(json.loads(captured.out)) == [str(a), str(b)]


@pytest.mark.skipif(not SHORT.exists(), reason="shared mocap data not present")
def test_short_real_clip_alone_is_labelled(capsys):
    assert cli.main(["segment", str(SHORT)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert all(s["period"] is None for s in doc["segments"])


def test_batch_on_a_terminal_draws_a_bar_under_its_lines(tmp_path, monkeypatch):
    """stderr an interactive terminal (outside CI): each file's line, then the bar of files done,
    redrawn in place, erased at the end; the JSON outputs as without it."""
    import io
    import sys

    class Tty(io.StringIO):
        def isatty(self):
            return True

    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    dm.write(a, dm.demonstrate([dm.Segment("stand", 3.0)], seed=1))
    dm.write(b, dm.demonstrate([dm.Segment("walk", 4.0)], seed=2))
    tty = Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    monkeypatch.delenv("CI", raising=False)
    monkeypatch.setenv("TERM", "xterm")
    assert cli.main(["segment", str(a), str(b), "--out-dir", str(tmp_path / "D")]) == 0
    err = tty.getvalue()
    assert "\r\033[Ksegment [##########----------] 1/2" in err
    assert f"\r\033[K[2/2] {b}: " in err and err.endswith("\r\033[K")
    assert sorted(p.name for p in (tmp_path / "D").iterdir()) == ["a.json", "b.json"]
