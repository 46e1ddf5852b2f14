"""Shared test setup: CPU only, quiet MJX import, paths to the shared real data."""

import os
import tempfile
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
# Compilation is most of the suite's time on 2 cores (30-60 s per MJX program), and many tests build
# the same program again: through a new jit wrapper, a new train.Programs, or in a subprocess (the
# CLI, the wheel, the sharded runs). JAX's persistent cache gives each of those the executable that
# was compiled first (the same HLO gives the same executable, so no result changes). One directory
# per pytest run, made by the first process that loads this file (pytest-xdist's workers inherit
# it), inherited by the subprocesses, and removed at the end; a user's own setting wins.
_OWN_CACHE = None
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _OWN_CACHE = os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="mjx-imitation-test-jax-cache-")

from mjx_imitation import xla_cpu  # noqa: E402

xla_cpu.configure()  # as the CLI does: batches of 50+ rollouts would race the LAPACK deadlock

import mjx_imitation._mjx  # noqa: E402,F401  (import MJX once, quietly)

PROJECT_ROOT = Path(__file__).resolve().parents[1]
MOCAP_DIR = PROJECT_ROOT.parent / "shared" / "data" / "mocap"


# The files whose tests take longest (minutes, mostly compiling in subprocesses), first: under
# `make test` (pytest-xdist, a file per worker) they then run beside the many short files instead of
# alone at the end. Only the order changes; every test still runs.
_LONGEST_FIRST = ("test_sharding.py", "test_install.py", "test_train.py", "test_cli_play.py",
                  "test_reliability.py", "test_cpu_batch.py", "test_playback.py", "test_segmentation.py")


def pytest_unconfigure(config):
    if _OWN_CACHE is not None and not hasattr(config, "workerinput"):  # the process that made it
        import shutil

        shutil.rmtree(_OWN_CACHE, ignore_errors=True)


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: order within a file kept


# ----------------------------------------------------------------------------------------------
# segmentation tests: the repertoire, demonstrator runs as recordings

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(scope="session")
def rep():
    """The default segmentation repertoire (MuJoCo C playback of the via-point files, ~5 s)."""
    from mjx_imitation import segmentation

    return segmentation.build_repertoire()


def demo_recording(demo, path="demo", keep=None):
    """A demonstrator run (its frames where ``keep``, default all) as a native Recording: frames
    numbered 0..n-1, full confidence."""
    from mjx_imitation.mocap.recording import Recording

    time, joints = demo.time, demo.joints
    if keep is not None:
        time, joints = time[keep], joints[keep]
    n = len(time)
    return Recording(path=path, format="native", time=time, joints=joints,
                     source_frame=np.arange(n), confidence=np.ones((n, 16)))  # fmt: skip
