"""The fast groups of scripts/reliability.py (FAST_GROUPS: clobbered inputs, numbers, config sizes,
parser limits, one error style; about 25 commands of a few seconds each, in subprocesses): every
case clean. The other groups run by the command in the script's docstring."""

from __future__ import annotations

import importlib.util
import sys

from conftest import PROJECT_ROOT


def _script():
    spec = importlib.util.spec_from_file_location("reliability", PROJECT_ROOT / "scripts" / "reliability.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_the_fast_reliability_cases_are_clean(tmp_path, capsys):
    script = _script()
    code = script.main(["--groups", ",".join(script.FAST_GROUPS), "--work", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert {r.group for r in script.RESULTS} == set(script.FAST_GROUPS)
    assert len(script.RESULTS) >= 25 and all(r.clean for r in script.RESULTS), out
    assert all(r.seconds > 0 and r.peak_rss_mb > 50 for r in script.RESULTS)  # measured, per case
    assert f"cases tried {len(script.RESULTS)}, clean {len(script.RESULTS)}, defects 0" in out
    assert not (tmp_path / "reference").exists()  # the fast groups launch no training run
