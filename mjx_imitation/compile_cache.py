"""The command line's persistent cache of compiled programs (JAX's compilation cache).

Every command compiles its programs anew in each process: an MJX update takes 30-160 s on a 2-core
CPU, and even ``segment`` or ``play`` compile a few dozen small programs (about 5 s). With the
cache on, a later process that builds the same program (the same computation, shapes, XLA flags,
JAX version and device kind) loads the executable compiled first instead: the same executable, so
no result changes.

The command line turns it on (:func:`configure`, from ``mjx_imitation.cli``); importing the
package does not. Where it lives:

* ``JAX_COMPILATION_CACHE_DIR`` when set (JAX reads it itself; the user's choice wins);
* else ``$XDG_CACHE_HOME/mjx_imitation/jax`` (``~/.cache/mjx_imitation/jax``), holding at most
  :data:`MAX_BYTES` (JAX evicts the least recently used entries past it);
* ``MJX_IMITATION_COMPILATION_CACHE=0`` turns it off; a directory that cannot be made leaves it off.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

__all__ = ["ENV_SWITCH", "MAX_BYTES", "MIN_COMPILE_S", "default_dir", "configure"]

ENV_SWITCH = "MJX_IMITATION_COMPILATION_CACHE"
MAX_BYTES = 2 << 30
"""The default directory's bound: 2 GiB (every program the test suite compiles takes about 22 MB)."""
MIN_COMPILE_S = 0.1
"""Programs that compile faster than this are not written (reading one costs about as much)."""


def default_dir(env: Mapping[str, str] = os.environ) -> Path:
    """``$XDG_CACHE_HOME/mjx_imitation/jax``, ``~/.cache/mjx_imitation/jax`` without it."""
    base = env.get("XDG_CACHE_HOME") or str(Path(env.get("HOME") or Path.home()) / ".cache")
    return Path(base) / "mjx_imitation" / "jax"


def configure(env: Mapping[str, str] = os.environ) -> Path | None:
    """Turn the cache on for this process, before its first compilation; returns its directory,
    or None when it is off (see the module docstring for where and when)."""
    if env.get(ENV_SWITCH, "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    if env.get("JAX_COMPILATION_CACHE_DIR"):
        return Path(env["JAX_COMPILATION_CACHE_DIR"])  # JAX's own setting, with its own defaults
    path = default_dir(env)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None  # a read-only home: the commands work, compiling as before
    import jax

    jax.config.update("jax_compilation_cache_dir", str(path))
    try:  # JAX bounds the directory only with filelock (a dependency of the package)
        import filelock  # noqa: F401

        jax.config.update("jax_compilation_cache_max_size", MAX_BYTES)
    except ImportError:
        pass
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    return path
