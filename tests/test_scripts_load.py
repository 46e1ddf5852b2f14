"""Every script of scripts/ loads: its imports and top-level set-up run (run_path with another
__name__, so main() does not start). A script that reaches for a name the package does not have
fails here rather than in the middle of `make demo` or a benchmark."""

import runpy

import pytest

from conftest import PROJECT_ROOT

SCRIPTS = sorted(p.name for p in (PROJECT_ROOT / "scripts").glob("*.py"))


@pytest.mark.parametrize("name", SCRIPTS)
def test_script_loads(name):
    namespace = runpy.run_path(str(PROJECT_ROOT / "scripts" / name), run_name="loaded_by_test")
    assert callable(namespace.get("main")), f"scripts/{name} has no main()"
