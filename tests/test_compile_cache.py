"""The command line's persistent compilation cache (mjx_imitation.compile_cache): where it lives,
when it is off, and that a second command loads what the first compiled, with the same output."""

import os
import subprocess
import sys
from pathlib import Path

from conftest import MOCAP_DIR, PROJECT_ROOT
from mjx_imitation import compile_cache


def test_the_default_directory_follows_xdg_cache_home_then_home(tmp_path):
    assert compile_cache.default_dir({"XDG_CACHE_HOME": str(tmp_path)}) == tmp_path / "mjx_imitation" / "jax"
    assert compile_cache.default_dir({"HOME": "/home/u"}) == Path("/home/u/.cache/mjx_imitation/jax")


def test_off_by_the_switch_and_jaxs_own_setting_wins(tmp_path):
    for off in ("0", "false", "No", " off "):
        assert compile_cache.configure({compile_cache.ENV_SWITCH: off, "XDG_CACHE_HOME": str(tmp_path)}) is None
    mine = tmp_path / "mine"
    assert compile_cache.configure({"JAX_COMPILATION_CACHE_DIR": str(mine)}) == mine
    assert not (tmp_path / "mjx_imitation").exists()  # nothing made, JAX's config untouched


def test_a_directory_that_cannot_be_made_leaves_it_off(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert compile_cache.configure({"XDG_CACHE_HOME": str(blocker)}) is None


def test_a_second_command_loads_the_first_ones_programs(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env.update(XDG_CACHE_HOME=str(tmp_path / "cache"), JAX_PLATFORMS="cpu")
    rec = MOCAP_DIR / "utkinect" / "joints" / "joints_s01_e01.txt"
    cmd = [sys.executable, "-m", "mjx_imitation", "segment", str(rec)]
    first = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=PROJECT_ROOT, timeout=600)
    assert first.returncode == 0 and first.stderr == "", first.stderr
    cache = tmp_path / "cache" / "mjx_imitation" / "jax"
    written = sorted(p.name for p in cache.iterdir())
    assert written, "nothing was cached"
    second = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=PROJECT_ROOT, timeout=600)
    assert second.returncode == 0 and second.stderr == "", second.stderr
    assert second.stdout == first.stdout
    assert sorted(p.name for p in cache.iterdir()) == written  # all loaded, nothing compiled anew
