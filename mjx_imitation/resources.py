"""Resource bounds checked before any work starts: the memory a training launch will need against
what its device has, the size and kind of the files a user gives, and the strict YAML loader that
reads them (config and via-point files alike).

Memory of a launch. One update is one compiled program over a chunk of C = devices.chunk_size(R)
runs, each run's M + 1 trials vmapped, so a device holds C x (M + 1) rollouts at once (the
baseline's fit: its own chunk x (fit policies + 1)). A rollout's peak is its simulator state
(mjx.Data, carried through the physics scan, with XLA's temporaries of one step) and what it
records per control step (observations kept for the similarity). Calibration (2-core CPU,
2026-12-15, ``docs/perf.md`` "Reliability"): one mjx.Data of the robot is 25.8 KB; XLA's compiled
memory analysis of a vmapped rollout gives 37 KB of temporaries per rollout at 25 control steps
and about 310 bytes per further control step (temporaries and outputs); the peak RSS of a launch
grows by 133 KB per rollout at 25 control steps (M = 2 -> 2,000). The constants below give 155 KB
there, and 3x XLA's per-step figure: the estimate errs high, so a launch it lets through fits.

Everything is computed from shapes (``jax.eval_shape``): nothing is allocated or compiled.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import yaml

from mjx_imitation.errors import ConfigError, InputFileError

# Per rollout: DATA_FACTOR x the bytes of one mjx.Data, plus STEP_BYTES per control step.
DATA_FACTOR = 5.0
STEP_BYTES = 1024
# The process itself: the runtime, the model, the compiled programs, the host-side state.
BASE_BYTES = 1 << 30

MOTION_FILE_MAX_BYTES = 1 << 20  # a via-point file is a few kB (an export about 20 kB)
RECORDING_FILE_MAX_BYTES = 1 << 30  # the largest real recordings in ../shared are a few MB

# Time bounds, so that no number a user gives can start a simulation that never ends or that fills
# the memory with its trajectory. A motion (a via-point file) lasts at most MOTION_MAX_SECONDS: a
# loop's period and the last via-point's time. One simulation (play, render, view, bench, a trial)
# lasts at most SIM_MAX_SECONDS and SIM_MAX_CONTROL_STEPS servo updates: enough for the default
# playback of any motion file (five cycles of a loop), and a trajectory of a few hundred MB.
MOTION_MAX_SECONDS = 3600.0  # 1 h (the repertoire's cycles last about a second)
SIM_MAX_SECONDS = 6 * 3600.0  # 6 h
SIM_MAX_CONTROL_STEPS = 1_080_000  # 6 h at the default 50 Hz servo rate

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a pipe"), (stat.S_ISSOCK, "a socket"))


def _size(n: float) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{int(n)} bytes"


def check_input_file(path, limit: int, what: str) -> None:
    """Refuse what cannot be read in bounded time: a path that is not a regular file (a directory,
    /dev/zero, a pipe) or one over ``limit`` bytes. A missing path is left to the reader's own
    message. Raises InputFileError naming the file."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return
    except OSError as err:
        raise InputFileError(path, f"cannot read the file: {err.strerror or err}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = next((name for test, name in _KINDS if test(st.st_mode)), "not a regular file")
        raise InputFileError(path, f"is {kind}, not a {what} file")
    if st.st_size > limit:
        raise InputFileError(path, f"{st.st_size} bytes, over the {_size(limit)} a {what} file may have")


class StrictYamlLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys (the last one would win silently) and reads ``1e-3``
    as a float (as YAML 1.2 does). Merge keys (``<<: *anchor``) merge the anchored mapping in, the
    mapping's own keys winning over merged ones; a key written twice in one mapping is still
    refused. A subclass words the duplicate-key message (:meth:`duplicate_key_message`) and may
    leave merge keys unflattened (``flatten_merge_keys = False``: ``<<`` is then refused as an
    unknown tag)."""

    flatten_merge_keys = True

    def duplicate_key_message(self, key, first: yaml.Mark) -> str:
        """The message for ``key`` met again; ``first`` marks its first occurrence."""
        return f"duplicate key {key!r}"

    def _check_unique_keys(self, node) -> None:
        """Refuse a key written twice among a mapping node's own keys (merge keys aside), once per
        node and before any merge adds the anchored mapping's keys."""
        if getattr(node, "_unique_keys_checked", False):
            return
        node._unique_keys_checked = True
        seen = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node)
            try:
                first = seen.get(key)
            except TypeError:
                continue  # unhashable key: the base class reports it
            if first is not None:
                raise yaml.constructor.ConstructorError(
                    None, None, self.duplicate_key_message(key, first), key_node.start_mark)
            seen[key] = key_node.start_mark

    def flatten_mapping(self, node):
        self._check_unique_keys(node)
        if self.flatten_merge_keys:
            super().flatten_mapping(node)

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            self._check_unique_keys(node)
        return super().construct_mapping(node, deep=deep)


def parse_failure(err: BaseException) -> str:
    """One line saying why a YAML or JSON parser failed with ``err`` where it is not a syntax
    error: nesting deeper than the parser can follow (RecursionError), an integer longer than
    Python's int-string limit (``sys.get_int_max_str_digits()``, 4300 digits by default), or any
    other exception (its type and first line)."""
    import sys

    if isinstance(err, RecursionError):
        return "nested too deeply (more levels of lists or mappings than the parser can follow)"
    text = str(err)
    if isinstance(err, ValueError) and "integer string conversion" in text:
        digits = re.search(r"value has (\d+) digits", text)
        size = f"of {digits.group(1)} digits" if digits else "too long"
        return f"an integer {size}, over the {sys.get_int_max_str_digits()} digits a number may have"
    first = text.strip().splitlines()[0] if text.strip() else ""
    return f"{type(err).__name__}: {first}" if first else type(err).__name__


StrictYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


# ----------------------------------------------------------------------------------------------
# memory of a launch


def data_bytes(model) -> int:
    """Bytes of one mjx.Data of ``model`` (from shapes only)."""
    import jax
    import numpy as np

    from mjx_imitation._mjx import mjx

    shapes = jax.eval_shape(lambda: mjx.make_data(model))
    return int(sum(np.prod(s.shape) * s.dtype.itemsize for s in jax.tree_util.tree_leaves(shapes)))


def rollout_bytes(model, spec) -> int:
    """Estimated peak bytes of one rollout of ``spec`` (a rollout.RolloutSpec) in a batch."""
    return int(DATA_FACTOR * data_bytes(model) + STEP_BYTES * spec.num_control_steps)


def launch_rollouts(setup) -> list[tuple[str, int]]:
    """(the config key that sets it, rollouts one device holds at once) per program of a launch."""
    from mjx_imitation import devices

    cfg, runs = setup.cfg, setup.runs
    out = [("learning.num_policies", devices.chunk_size(runs.count) * (cfg.learning.num_policies + 1))]
    if setup.fit_updates:
        fit_runs = int(sum(bool(b) for b in runs.baseline))
        out.append(("sweep.baseline_fit_policies",
                    devices.chunk_size(fit_runs) * (cfg.sweep.baseline_fit_policies + 1)))
    return out


def trial_host_bytes(setup) -> int:
    """Estimated bytes one trial of an update holds on the host with the MuJoCo C engine, besides
    its trajectory (bounded apart by engine_memory_gb): its parameters, perturbation signs and the
    servo-limit projection's via-point arrays (float32)."""
    K, J = setup.walk.num_viapoints, setup.walk.num_joints
    return 4 * (8 * setup.layout.size + 40 * K * J)


def per_rollout_bytes(setup) -> int:
    """One rollout's estimated peak bytes in a launch of the config's engine."""
    if setup.cfg.engine == "mujoco":
        return trial_host_bytes(setup)
    return rollout_bytes(setup.model, setup.spec)


def launch_bytes(setup) -> tuple[int, str, int]:
    """(estimated peak bytes on one device, the key of the largest program, its rollouts).

    The MuJoCo C engine (``engine: mujoco``) adds its trajectory memory, at most
    ``engine_memory_gb``, to the per-trial host arrays."""
    key, rollouts = max(launch_rollouts(setup), key=lambda kr: kr[1])
    state = 4 * setup.runs.count * (setup.layout.size * (len(setup.history_updates()) + 2)
                                    + 32 * setup.total_updates)  # the host-side state, float32
    extra = int(setup.cfg.engine_memory_gb * 1024**3) if setup.cfg.engine == "mujoco" else 0
    return BASE_BYTES + extra + rollouts * per_rollout_bytes(setup) + state, key, rollouts


def available_bytes(device=None) -> tuple[int | None, str]:
    """(bytes free for a launch on ``device`` (default: JAX's first), what that is); None if unknown.

    GPU/TPU: the allocator's bytes_limit less bytes_in_use (jax memory_stats). CPU: the memory
    available to this process (psutil if installed, else /proc/meminfo MemAvailable, else free
    pages), bounded by a cgroup v2 limit (a container) when one is set.
    """
    import jax

    device = device or jax.devices()[0]
    if device.platform != "cpu":
        stats = device.memory_stats() or {}
        if "bytes_limit" in stats:
            free = int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
            return free, f"{device.platform}:{device.device_kind} memory"
        return None, f"{device.platform} memory"
    free = _host_available()
    cgroup = _cgroup_available()
    if cgroup is not None and (free is None or cgroup < free):
        return cgroup, "the container's memory (cgroup)"
    return free, "available RAM"


def _host_available() -> int | None:
    try:
        import psutil
    except ImportError:
        psutil = None
    if psutil is not None:
        return int(psutil.virtual_memory().available)
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _cgroup_available() -> int | None:
    base = Path("/sys/fs/cgroup")
    try:
        limit = (base / "memory.max").read_text().strip()
        if limit == "max":
            return None
        return int(limit) - int((base / "memory.current").read_text().strip())
    except (OSError, ValueError):
        return None


def check_rollouts(count: int, model, spec, what: str, device=None) -> int:
    """Refuse a batch of ``count`` rollouts of ``spec`` that cannot fit on ``device`` (e.g.
    ``bench --batch``): ConfigError naming ``what`` and the estimate. Returns the estimate."""
    per = rollout_bytes(model, spec)
    need = BASE_BYTES + int(count) * per
    have, where = available_bytes(device)
    if have is not None and need > have:
        raise ConfigError(f"{what}: about {_size(need)} of memory ({count} rollouts x {_size(per)} each, "
                          f"plus {_size(BASE_BYTES)}), more than the {_size(have)} of {where}")
    return need


def check_launch(setup, placement=None) -> int:
    """Refuse, before anything is compiled, a launch whose estimated memory (:func:`launch_bytes`)
    exceeds what its device has (:func:`available_bytes`). Returns the estimate (bytes).

    Raises ConfigError naming the estimate, the key that sets the largest program and the limit.
    """
    need, key, rollouts = launch_bytes(setup)
    device = placement.devices[0] if placement is not None else None
    have, what = available_bytes(device)
    if have is not None and need > have:
        cfg = setup.cfg
        value = cfg.learning.num_policies if key == "learning.num_policies" else cfg.sweep.baseline_fit_policies
        raise ConfigError(
            f"{key}={value}: this launch needs about {_size(need)} of memory ({rollouts} rollouts at once "
            f"x {_size(per_rollout_bytes(setup))} each, plus {_size(BASE_BYTES)}), more than "
            f"the {_size(have)} of {what}; lower {key}, the runs or trial.walking_steps")
    return need
