"""Shared test setup: CPU only, quiet MJX import, paths to the shared real data."""

import os
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

from mjx_imitation import xla_cpu  # noqa: E402

xla_cpu.configure()  # as the CLI does: batches of 50+ rollouts would race the LAPACK deadlock

import mjx_imitation._mjx  # noqa: E402,F401  (import MJX once, quietly)

PROJECT_ROOT = Path(__file__).resolve().parents[1]
MOCAP_DIR = PROJECT_ROOT.parent / "shared" / "data" / "mocap"
