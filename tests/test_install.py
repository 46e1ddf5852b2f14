"""The package as a user installs it: a wheel in a fresh virtual environment, run elsewhere.

The wheel is built from a copy of the sources (pyproject.toml, README.md, mjx_imitation/) with the
current environment's setuptools (no build isolation, no download), installed without its
dependencies into a new virtual environment that sees this environment's site-packages only as a
plain path entry (so JAX and MuJoCo are found, but the editable install's import hook is not),
and every command runs from a scratch directory, away from the source tree. What fails here and
not in the other tests is package data that did not make it into the wheel, or code that finds
its files relative to the repository instead of through importlib.resources.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import venv
from pathlib import Path

import pytest

import mjx_imitation

PROJECT_ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 600  # one command; the whole test takes about 1-2 minutes on 2 cores


def _setuptools_builds_wheels() -> bool:
    try:
        from importlib.metadata import version

        major, minor = (int(x) for x in version("setuptools").split(".")[:2])
    except Exception:
        return False
    return (major, minor) >= (70, 1)  # older ones need the separate `wheel` package


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(python, mjx-imitation script, environment, scratch directory) of the fresh install."""
    if not _setuptools_builds_wheels():
        pytest.skip("setuptools >= 70.1 is needed to build the wheel offline (pip install -e '.[test]')")
    root = tmp_path_factory.mktemp("install")
    src = root / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(PROJECT_ROOT / name, src / name)
    shutil.copytree(PROJECT_ROOT / "mjx_imitation", src / "mjx_imitation",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    wheels = root / "wheels"
    _check([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "--no-index",
            str(src), "-w", str(wheels)], cwd=root)
    (wheel,) = wheels.glob("mjx_imitation-*.whl")

    env_dir = root / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    _check([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps",
            "--no-index", str(wheel)], cwd=root)
    purelib = Path(_check([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          cwd=root).stdout.strip())
    # This environment's packages as plain path entries, after the new site-packages: .pth files
    # in them (the editable install's hook among them) are not run.
    (purelib / "zz_dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")

    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["JAX_PLATFORMS"] = "cpu"
    work = root / "work"
    work.mkdir()
    return python, env_dir / "bin" / "mjx-imitation", env, work


def _check(cmd, cwd, env=None) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT_S)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    return proc


def test_installed_package_is_the_wheel(installed):
    python, script, env, work = installed
    out = _check([python, "-c", "import mjx_imitation, mujoco; print(mjx_imitation.__file__)"], work, env)
    where = Path(out.stdout.strip())
    assert where.is_relative_to(python.parent.parent), where
    assert not where.is_relative_to(PROJECT_ROOT)
    version = _check([python, "-m", "mjx_imitation", "--version"], work, env).stdout
    assert version == f"mjx-imitation {mjx_imitation.__version__}\n"
    assert _check([script, "--version"], work, env).stdout == version


def test_play_segment_train_from_the_wheel(installed):
    python, script, env, work = installed
    doc = json.loads(_check([script, "play", "walk", "--engine", "mujoco", "--seconds", "1"], work, env).stdout)
    assert doc["motion"] == "walk" and doc["engine"] == "mujoco"
    assert doc["sim_seconds"] == pytest.approx(1.0) and doc["fell"] is False and doc["distance_m"] > 0

    # A recording of the package's own demonstrator: standing, then walking (native CSV).
    _check([python, "-c",
            "from mjx_imitation import demonstrator as d\n"
            "d.write('person.csv', d.demonstrate([d.Segment('stand', 1.0), d.Segment('walk', 6.0, period=1.1)],"
            " seed=0))"], work, env)
    seg = json.loads(_check([script, "segment", "person.csv"], work, env).stdout)
    assert "walk" in {s["motion"] for s in seg["segments"]}

    # The packaged quick config by name, shrunk to one update of one run of two trials.
    overrides = ["learning.num_updates=1", "learning.num_policies=2", "sweep.w_s=[0.0]",
                 "sweep.runs_per_weight=1", "sweep.baseline=false", "trial.walking_steps=1",
                 "demo.path=person.csv"]
    cmd = [script, "train", "quick", "--out", "run", "--no-report"]
    for o in overrides:
        cmd += ["--set", o]
    _check(cmd, work, env)
    metrics = json.loads((work / "run" / "metrics.json").read_text())
    assert (work / "run" / "config.yaml").exists()
    assert metrics["completed_updates"] == 1 and len(metrics["runs"]) == 1
