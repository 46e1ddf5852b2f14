"""Devices for the sweep: which ones (``devices: 1 | N | all``), the mesh over them, and the run
axis sharded across it with JAX's own SPMD (``jax.sharding.Mesh`` + ``NamedSharding`` +
``jax.shard_map``), on one host or, after ``jax.distributed.initialize()``, on several.

Design (docs/perf.md, "Multi-device"):

- What is sharded is the RUN axis R of the sweep (w_S x seed, plus the baseline's runs). Every
  run's M + 1 trials stay on one device, so nothing is reduced across devices: the per-run means
  over the M trials, the fall counts and the policy-gradient averages are all computed within one
  device, with no collective in the update.
- The same answer on any number of devices (issue 13): the runs are processed in CHUNKS of a fixed
  size C = :func:`chunk_size` (R) = ceil(R / CHUNKS), a function of R alone, never of the device
  count. Every chunk goes through the same compiled program, a vmap over C runs, on one device:
  with one device the chunks are calls of ``jax.jit(fn)`` one after the other; with n devices each
  call (a "round") is ``shard_map`` of the same fn over n chunks, one per device. Same program, same
  shapes, so every run sees the same kernels, whatever n, and the results are bitwise those of one
  device (measured on fake CPU devices, tests/test_sharding.py). Without chunking each device's
  program was compiled for R / n runs, XLA picked other kernels for that batch, the last bits
  differed, Eq. 10's comparisons flipped on them and the runs diverged (docs/perf.md). The price is
  a smaller batch per call on one device (C runs instead of R): measured in docs/perf.md.
- Padding: R is padded to the next multiple of C x n (whole rounds) with copies of the last run
  (its state, run parameters and PRNG key); the copies are computed and dropped.
- PRNG keys are made by ``sweep.run_keys`` for all R runs on the host, as before, and only then
  cut into chunks: what a run draws depends only on (seed, run, phase, update).
- ``devices: 1`` (the default): :func:`placement_for` returns None, and the chunks run with plain
  ``jax.jit`` on the default device (no mesh).

Several hosts: set ``MJX_IMITATION_DISTRIBUTED=1`` (jax.distributed.initialize() with JAX's
cluster auto-detection: SLURM, Open MPI, ...), or set all of ``JAX_COORDINATOR_ADDRESS``,
``JAX_NUM_PROCESSES`` and ``JAX_PROCESS_ID`` (passed on; ``MJX_IMITATION_DISTRIBUTED=0`` turns
this off). Every process runs the same ``mjx-imitation train`` command; ``devices: all`` (or N, a
multiple of the number of processes: N / processes local devices of each) then spans the hosts.
Every process builds the same host arrays (keys, state), each puts its own shards on its own
devices (``jax.make_array_from_callback``), and the results are gathered back to every process
(``multihost_utils.process_allgather``), so the state between updates is identical everywhere.
Process 0 writes the run directory; the others keep a private scratch copy (see train.py).
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Callable, Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjx_imitation.errors import ConfigError

RUN_AXIS = "runs"
DISTRIBUTED_ENV = "MJX_IMITATION_DISTRIBUTED"
_JAX_ENV = ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID")
_OFF = ("0", "false", "no", "off")

# The run axis is cut into this many chunks (the device count the chunks are laid out for: up to 8
# devices, every device gets work; more devices only add rounds of padding). Changing it changes the
# chunk size, hence the kernels, hence the last bits of every sweep's results: it is part of what a
# run computes, like the config, and is not derived from the devices present.
CHUNKS = 8


def distributed_requested(env=None) -> bool:
    """Whether the environment asks for jax.distributed.initialize() (opt-in, see the module doc)."""
    env = os.environ if env is None else env
    flag = env.get(DISTRIBUTED_ENV, "").strip().lower()
    if flag in _OFF:
        return False
    return bool(flag) or all(env.get(k) for k in _JAX_ENV)


def initialize_distributed(env=None) -> bool:
    """Call jax.distributed.initialize() when the environment asks for it (and it has not been called).

    Returns True when this is (now) a multi-process run. Must come before anything that starts a
    JAX backend (jax.devices(), the first computation); train() calls it first thing.
    """
    env = os.environ if env is None else env
    if jax.distributed.is_initialized():
        return True
    if not distributed_requested(env):
        return False
    kwargs = {}
    if env.get("JAX_COORDINATOR_ADDRESS"):
        kwargs["coordinator_address"] = env["JAX_COORDINATOR_ADDRESS"]
    for var, arg in (("JAX_NUM_PROCESSES", "num_processes"), ("JAX_PROCESS_ID", "process_id")):
        if env.get(var):
            try:
                kwargs[arg] = int(env[var])
            except ValueError:
                raise ConfigError(f"{var}: expected an integer, got {env[var]!r}") from None
    try:
        jax.distributed.initialize(**kwargs)
    except (RuntimeError, ValueError) as err:
        raise ConfigError(f"{DISTRIBUTED_ENV}: jax.distributed.initialize() failed: {err}") from None
    return True


def select(setting) -> list:
    """The devices the ``devices`` config key names: 1 (the default device), N (the first N) or 'all'.

    Raises ConfigError naming the key when more are asked for than are visible (before anything
    compiles). With several processes, N must be a multiple of the process count and every
    process contributes N / processes of its local devices.
    """
    visible = jax.devices()
    kinds = sorted({f"{d.platform}:{d.device_kind}" for d in visible})
    n = len(visible) if setting == "all" else setting
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError(f"devices: expected a number >= 1 or 'all', got {setting!r}")
    if n > len(visible):
        raise ConfigError(f"devices: {n} requested but only {len(visible)} visible "
                          f"({', '.join(kinds)}); use devices: all or a number <= {len(visible)}")
    procs = jax.process_count()
    if procs == 1:
        return list(visible[:n])
    if n % procs:
        raise ConfigError(f"devices: {n} is not a multiple of the {procs} processes (every process "
                          "must hold the same number of the devices); use devices: all")
    per = n // procs
    chosen = []
    for p in range(procs):
        local = [d for d in visible if d.process_index == p]
        if len(local) < per:
            raise ConfigError(f"devices: {n} over {procs} processes needs {per} devices on each, "
                              f"process {p} has {len(local)}")
        chosen += local[:per]
    return chosen


@dataclasses.dataclass(frozen=True, eq=False)
class Placement:
    """A 1-D mesh over the chosen devices, its axis named ``runs``; shards run-batched arrays."""

    devices: tuple
    mesh: Mesh

    @classmethod
    def over(cls, devices: Sequence) -> "Placement":
        devices = tuple(devices)
        return cls(devices, Mesh(np.asarray(devices, dtype=object), (RUN_AXIS,)))

    @property
    def size(self) -> int:
        return len(self.devices)

    @property
    def key(self) -> tuple:
        """Identifies the program's device set (memoisation keys)."""
        return tuple((d.process_index, d.platform, d.id) for d in self.devices)

    @property
    def sharding(self) -> NamedSharding:
        """The leading (run) axis split over the mesh, every other axis whole."""
        return NamedSharding(self.mesh, PartitionSpec(RUN_AXIS))

    def padded(self, runs: int, chunk: int = 1) -> int:
        """Runs rounded up to whole rounds: a multiple of chunk x the device count."""
        width = chunk * self.size
        return max(1, math.ceil(runs / width)) * width

    def put(self, x, runs_padded: int) -> jax.Array:
        """A host array [R, ...] padded with copies of its last row to [runs_padded, ...] and put on
        the mesh, run axis sharded. Every process passes the same x; each puts only its own shards."""
        host = _pad_runs(np.asarray(x), runs_padded)
        return jax.make_array_from_callback(host.shape, self.sharding, lambda index: host[index])

    def gather(self, x: jax.Array, runs: int) -> np.ndarray:
        """The whole array back on the host of every process, padding dropped."""
        if x.is_fully_addressable:
            host = np.asarray(x)
        else:
            from jax.experimental import multihost_utils

            host = np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return host[:runs]

    def shard(self, fn: Callable) -> Callable:
        """``fn`` (batched over a leading run axis, each run independent) on the mesh: jitted
        ``shard_map``, each device running fn on its slice of the run axis, no communication."""
        spec = PartitionSpec(RUN_AXIS)
        # check_vma=False: there are no collectives to type-check, and MJX's loops carry
        # per-device-constant initial values that the check would reject.
        return jax.jit(jax.shard_map(fn, mesh=self.mesh, in_specs=spec, out_specs=spec, check_vma=False))


def chunk_size(runs: int, chunks: int | None = None) -> int:
    """C, the runs of one chunk: ceil(runs / chunks) (>= 1; chunks default CHUNKS). A function of the
    run count only."""
    return max(1, math.ceil(int(runs) / (CHUNKS if chunks is None else chunks)))


def _pad_runs(host: np.ndarray, runs_padded: int) -> np.ndarray:
    """host [R, ...] with copies of its last row appended up to [runs_padded, ...]."""
    if host.shape[0] >= runs_padded:
        return host
    return np.concatenate([host, np.repeat(host[-1:], runs_padded - host.shape[0], axis=0)])


def _num_runs(args) -> int:
    runs = {int(np.shape(leaf)[0]) for leaf in jax.tree_util.tree_leaves(args)}
    if len(runs) != 1:
        raise ValueError(f"chunked_runs: the inputs disagree on the number of runs: {sorted(runs)}")
    (r,) = runs
    if r < 1:
        raise ValueError("chunked_runs: no runs")
    return r


def chunked_runs(fn: Callable, placement: Placement | None = None, chunks: int | None = None) -> Callable:
    """``fn(*arrays) -> pytree``, every input and output batched over a leading run axis and each run
    independent of the others (a vmap over runs), run chunk by chunk: C = chunk_size(R, chunks) runs
    per call of one compiled program, on one device (placement None) or n devices at a time
    (chunks: default CHUNKS, read at each call; 1 = the whole run axis in one call, as before issue 13).

    The returned callable takes host or device arrays with R runs (any R >= 1; PRNG keys as raw
    uint32 arrays) and returns numpy arrays with R runs (gathered to every process). R is padded to
    whole rounds of C x n runs with copies of the last run. Which device computes a run, and how
    many devices there are, changes nothing in the arithmetic of that run: every run goes through
    the same vmap-of-C program with the same shapes (the module doc). The rounds are dispatched
    one after another without waiting (JAX's asynchronous dispatch), then gathered.
    """
    n = count(placement)
    program = jax.jit(fn) if placement is None else placement.shard(fn)

    def call(*args):
        r = _num_runs(args)
        c = chunk_size(r, chunks)
        width = c * n
        padded = math.ceil(r / width) * width
        host = jax.tree_util.tree_map(lambda a: _pad_runs(np.asarray(a), padded), args)
        outs = []
        for start in range(0, padded, width):
            part = jax.tree_util.tree_map(lambda a: a[start:start + width], host)
            if placement is not None:
                part = jax.tree_util.tree_map(lambda a: placement.put(a, width), part)
            outs.append(program(*part))
        if placement is None:
            outs = [jax.tree_util.tree_map(np.asarray, o) for o in outs]
        else:
            outs = [jax.tree_util.tree_map(lambda a: placement.gather(a, width), o) for o in outs]
        return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs)[:r], *outs)

    call.program = program
    call.placement = placement
    return call


def model_device():
    """Where mjx.put_model puts the model: None (its default) with one process; with several, this
    process's first device (the default, jax.devices()[0], belongs to process 0, and a program may
    not close over arrays on another process's devices)."""
    return None if jax.process_count() == 1 else jax.local_devices()[0]


def placement_for(setting) -> Placement | None:
    """The Placement for the ``devices`` setting, or None for one device (the unsharded path).

    Initialises jax.distributed first when the environment asks for it.
    """
    initialize_distributed()
    chosen = select(setting)
    if len(chosen) == 1 and jax.process_count() == 1:
        return None
    return Placement.over(chosen)


def describe(placement: Placement | None) -> str:
    """"1 x gpu:NVIDIA H100 80GB HBM3" etc."""
    devs = placement.devices if placement is not None else (jax.devices()[0],)
    kinds = sorted({f"{d.platform}:{d.device_kind}" for d in devs})
    procs = len({d.process_index for d in devs})
    return f"{len(devs)} x {', '.join(kinds)}" + (f" over {procs} processes" if procs > 1 else "")


def count(placement: Placement | None) -> int:
    return 1 if placement is None else placement.size


def is_primary() -> bool:
    """Process 0 (the only process unless jax.distributed is initialised) writes the run directory."""
    return jax.process_index() == 0


def broadcast_from_primary(tree):
    """Process 0's values of a pytree of host arrays, on every process (identity with one process)."""
    if jax.process_count() == 1:
        return tree
    from jax.experimental import multihost_utils

    return jax.tree_util.tree_map(np.asarray, multihost_utils.broadcast_one_to_all(tree))


def checkpoint_options(directory) -> dict:
    """Extra orbax CheckpointManagerOptions: with several processes every process checkpoints on its
    own (process 0 into the run directory, the others into their scratch copy), so orbax must not
    wait for the other processes (and, so told, it does not create the directory itself)."""
    if jax.process_count() == 1:
        return {}
    import orbax.checkpoint as ocp
    from pathlib import Path

    Path(directory).mkdir(parents=True, exist_ok=True)
    me = jax.process_index()
    return {"create": False,
            "multiprocessing_options": ocp.options.MultiprocessingOptions(primary_host=me, active_processes={me})}


def scratch_dir(out_dir) -> "os.PathLike":
    """A private run directory for a process other than 0 (its files are a throwaway copy)."""
    import tempfile
    from pathlib import Path

    return Path(tempfile.mkdtemp(prefix=f"mjx-imitation-p{jax.process_index()}-{Path(out_dir).name}-"))
