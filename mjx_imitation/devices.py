"""Devices for the sweep: which ones (``devices: 1 | N | all``), the mesh over them, and the run
axis sharded across it with JAX's own SPMD (``jax.sharding.Mesh`` + ``NamedSharding`` +
``jax.shard_map``), on one host or, after ``jax.distributed.initialize()``, on several.

Design (docs/perf.md, "Multi-device"):

- What is sharded is the RUN axis R of the sweep (w_S x seed, plus the baseline's runs). Every
  run's M + 1 trials stay on one device, so nothing is reduced across devices: per device, the
  program is the one-device program over its R / n runs (``shard_map`` of the same ``vmap``),
  with no collective in the update. The per-run means over the M trials, the fall counts and the
  policy-gradient averages are all computed within one device. What may still differ from the
  one-device run, in the last bits of float32, is what XLA makes of a smaller batch: the
  per-device program is compiled for R / n runs instead of R, and batched kernels (matrix
  products, fused reductions) may round differently for another batch size, exactly as a
  one-device sweep of 4 runs and one of 1 run already do (measured on CPU: <= 1e-6 after an
  update; the falls and the rest equal; tests/test_sharding.py).
- When R is not a multiple of the device count n, the run axis is padded to the next multiple with
  copies of the last run (its state, w_S, penalty switch and PRNG key); the copies are computed and
  dropped. The padding costs at most n - 1 runs' worth of rollouts per update (the baseline's fit
  of 5 runs on 4 devices: 8 run slots, 2 per device).
- PRNG keys are made by ``sweep.run_keys`` for all R runs on the host, as before, and only then
  split over devices: what a run draws depends only on (seed, run, phase, update).
- ``devices: 1`` (the default) is not routed through any of this: :func:`placement_for` returns
  None and ``sweep.make_update`` keeps its plain ``jax.jit``.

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

    def padded(self, runs: int) -> int:
        """Runs rounded up to a multiple of the device count."""
        return max(1, math.ceil(runs / self.size)) * self.size

    def put(self, x, runs_padded: int) -> jax.Array:
        """A host array [R, ...] padded with copies of its last row to [runs_padded, ...] and put on
        the mesh, run axis sharded. Every process passes the same x; each puts only its own shards."""
        host = np.asarray(x)
        if host.shape[0] < runs_padded:
            host = np.concatenate([host, np.repeat(host[-1:], runs_padded - host.shape[0], axis=0)])
        return jax.make_array_from_callback(host.shape, self.sharding, lambda index: host[index])

    def gather(self, x: jax.Array, runs: int) -> np.ndarray:
        """The whole array back on the host of every process, padding dropped."""
        if x.is_fully_addressable:
            host = np.asarray(x)
        else:
            from jax.experimental import multihost_utils

            host = np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return host[:runs]

    def shard_runs(self, fn: Callable) -> Callable:
        """``fn(*arrays) -> pytree``, every input and output batched over a leading run axis and each
        run independent of the others (a vmap over runs), run on the mesh: each device runs fn on
        its slice of the runs (``shard_map``: no communication, no cross-device reduction).

        The returned callable takes host or device arrays with R runs (any R >= 1), pads R to a
        multiple of the device count, and returns numpy arrays with R runs, gathered to every process.
        """
        spec = PartitionSpec(RUN_AXIS)
        # check_vma=False: there are no collectives to type-check, and MJX's loops carry
        # per-device-constant initial values that the check would reject.
        mapped = jax.jit(jax.shard_map(fn, mesh=self.mesh, in_specs=spec, out_specs=spec, check_vma=False))

        def call(*args):
            leaves = jax.tree_util.tree_leaves(args)
            runs = {int(np.shape(leaf)[0]) for leaf in leaves}
            if len(runs) != 1:
                raise ValueError(f"shard_runs: the inputs disagree on the number of runs: {sorted(runs)}")
            (r,) = runs
            rp = self.padded(r)
            out = mapped(*jax.tree_util.tree_map(lambda a: self.put(a, rp), args))
            return jax.tree_util.tree_map(lambda a: self.gather(a, r), out)

        call.mapped = mapped
        call.placement = self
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
