"""Devices for the sweep: which ones (``devices: 1 | N | all``) and the run axis spread over them,
on one host or, after ``jax.distributed.initialize()``, on several.

Design (docs/perf.md, "Multi-device"):

- What is spread is the RUN axis R of the sweep (w_S x seed, the controls, the baseline's runs).
  Every run's M + 1 trials stay on one device, so nothing is reduced across devices: the per-run
  means over the M trials, the fall counts and the policy-gradient averages are all computed within
  one device, with no collective in the update.
- The same answer on any number of devices, bit for bit: the runs are processed in
  chunks of a fixed size C = :func:`chunk_size` (R) = ceil(R / CHUNKS), a function of R alone,
  never of the device count, and every chunk goes through ONE jitted program (a vmap over C runs,
  :class:`ChunkProgram`), compiled for each device it runs on as a one-device program: the same
  HLO through the same compiler pipeline, so the same kernels on every device. With n devices a
  round puts n chunks on the n devices at once (JAX's asynchronous dispatch); rounds follow each
  other. Not ``shard_map``: an SPMD program over n > 1 devices goes through XLA's partitioning
  pipeline, which rewrites the HLO (measured here: other multiply/add counts, other last bits than
  the one-device program of the same chunk), and Eq. 10's comparisons of A+, A0 and A- flip on
  last bits, after which the runs diverge (docs/perf.md). The price of chunking is a smaller batch
  per call on one device (C runs instead of R), measured in docs/perf.md, and one compilation per
  device (run in parallel threads).
- Padding: R is padded to whole rounds, a multiple of C x n, with copies of the last run (its
  state, run parameters and PRNG key); the copies are computed and dropped.
- PRNG keys are made by ``sweep.run_keys`` for all R runs on the host, as before, and only then
  cut into chunks: what a run draws depends only on (seed, run, phase, update).
- ``devices: 1`` (the default): :func:`placement_for` returns None and the chunks run one after
  another on the default device.

Several hosts: set ``MJX_IMITATION_DISTRIBUTED=1`` (jax.distributed.initialize() with JAX's
cluster auto-detection: SLURM, Open MPI, ...), or set all of ``JAX_COORDINATOR_ADDRESS``,
``JAX_NUM_PROCESSES`` and ``JAX_PROCESS_ID`` (passed on; ``MJX_IMITATION_DISTRIBUTED=0`` turns
this off). Every process runs the same ``mjx-imitation train`` command; ``devices: all`` (or N, a
multiple of the number of processes: N / processes local devices of each) then spans the hosts.
Every process builds the same host arrays (keys, state), each runs the chunks of its own devices,
and the results are gathered back to every process (``multihost_utils.process_allgather``), so
the state between updates is identical everywhere.
Process 0 writes the run directory; the others keep a private scratch copy (see train.py).
"""

from __future__ import annotations

import dataclasses
import math
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Sequence

import jax
import numpy as np

from mjx_imitation.errors import ConfigError

DISTRIBUTED_ENV = "MJX_IMITATION_DISTRIBUTED"
_JAX_ENV = ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID")
_OFF = ("0", "false", "no", "off")

# The run axis is cut into this many chunks by default (the device count the chunks are laid out
# for: up to 8 devices, every device gets work; more devices only add rounds of padding). Changing it
# changes the chunk size, hence the kernels, hence the last bits of every sweep's results: it is
# part of what a run computes (the config's `chunks`, whose default this is), not derived from the
# devices present.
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
    """The chosen devices, in order (process by process); chunk j of a round runs on devices[j]."""

    devices: tuple

    @classmethod
    def over(cls, devices: Sequence) -> "Placement":
        return cls(tuple(devices))

    @property
    def size(self) -> int:
        return len(self.devices)

    def padded(self, runs: int, chunk: int = 1) -> int:
        """Runs rounded up to whole rounds: a multiple of chunk x the device count."""
        width = chunk * self.size
        return max(1, math.ceil(runs / width)) * width


def _device_key(device) -> tuple:
    return (device.process_index, device.platform, device.id)


def _default_device():
    """Where jax.jit runs uncommitted inputs (jax.devices()[0] unless jax_default_device says otherwise)."""
    (device,) = jax.device_put(np.zeros((), np.float32)).devices()
    return device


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
        raise ValueError(f"ChunkProgram: the inputs disagree on the number of runs: {sorted(runs)}")
    (r,) = runs
    if r < 1:
        raise ValueError("ChunkProgram: no runs")
    return r


class ChunkProgram:
    """``fn(*arrays) -> pytree``, every input and output batched over a leading run axis and each run
    independent of the others (a vmap over runs), run chunk by chunk: C = chunk_size(R, chunks) runs
    per call (chunks: default CHUNKS, read at each call; 1 = the whole run axis in one call, as
    the widest batch).

    ``program(placement, *args)`` takes host or device arrays with R runs (any R >= 1; PRNG keys as
    raw uint32 arrays) and returns numpy arrays with R runs (gathered to every process). R is padded
    to whole rounds of C x n runs with copies of the last run; round k puts chunk k n + j on
    placement.devices[j] (placement None: the default device, n = 1). The one ``jax.jit(fn)`` is
    compiled once per device and chunk shape (the compiled programs are kept in this object, so
    one ChunkProgram serves every device set), each as a one-device program: whichever device
    computes a run, and however many there are, it meets the same kernels.
    """

    def __init__(self, fn: Callable, chunks: int | None = None):
        self._jit = jax.jit(fn)
        self._compiled: dict = {}
        self.chunks = chunks

    def __len__(self) -> int:
        """Compilations so far (one per device and chunk shape)."""
        return len(self._compiled)

    def _programs(self, devices: list, chunk) -> list:
        """The compiled program for each device, compiling the missing ones: lowered one after
        another (the trace is shared), compiled in parallel threads."""
        sig = tuple((np.shape(a), np.asarray(a).dtype.str) for a in jax.tree_util.tree_leaves(chunk))
        missing = [d for d in devices if (_device_key(d), sig) not in self._compiled]
        if missing:
            lowered = [self._jit.lower(*jax.device_put(chunk, d)) for d in missing]
            with ThreadPoolExecutor(max_workers=len(lowered)) as pool:
                for d, compiled in zip(missing, pool.map(lambda low: low.compile(), lowered)):
                    self._compiled[(_device_key(d), sig)] = compiled
        return [self._compiled[(_device_key(d), sig)] for d in devices]

    def __call__(self, placement: "Placement | None", *args):
        devs = (_default_device(),) if placement is None else placement.devices
        n = len(devs)
        me = jax.process_index()
        local = [j for j, d in enumerate(devs) if d.process_index == me]
        r = _num_runs(args)
        c = chunk_size(r, self.chunks)
        rounds = math.ceil(r / (c * n))
        host = jax.tree_util.tree_map(lambda a: _pad_runs(np.asarray(a), rounds * n * c), args)

        def chunk(i):
            return jax.tree_util.tree_map(lambda a: a[i * c:(i + 1) * c], host)

        programs = self._programs([devs[j] for j in local], chunk(local[0]))
        # Dispatch every round before reading any result back (the devices work side by side).
        outs = [[program(*jax.device_put(chunk(k * n + j), devs[j])) for program, j in zip(programs, local)]
                for k in range(rounds)]
        # leaf [rounds, local devices, C, ...] on the host
        mine = jax.tree_util.tree_map(lambda *xs: np.stack(xs).reshape(rounds, len(local), *np.shape(xs[0])),
                                      *[o for row in outs for o in row])
        if len(local) < n:  # several processes, each holding its devices' chunks: all of them to all
            from jax.experimental import multihost_utils

            gathered = multihost_utils.process_allgather(mine, tiled=False)  # [processes, rounds, local, ...]
            # where each process's chunks go: its devices' places in the placement, process by process
            order = [j for p in range(jax.process_count()) for j, d in enumerate(devs) if d.process_index == p]

            def reorder(a):
                a = np.moveaxis(np.asarray(a), 0, 1).reshape(rounds, n, *np.shape(a)[3:])
                out = np.empty_like(a)
                out[:, order] = a
                return out

            mine = jax.tree_util.tree_map(reorder, gathered)
        return jax.tree_util.tree_map(lambda a: a.reshape(rounds * n * c, *a.shape[3:])[:r], mine)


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


def is_primary() -> bool:
    """Process 0 (the only process unless jax.distributed is initialised) writes the run directory."""
    return jax.process_index() == 0


def broadcast_from_primary(tree):
    """Process 0's values of a pytree of host arrays, on every process (identity with one process),
    bit for bit: floats travel as their bits, since broadcast_one_to_all sums process 0's value
    with the others' zeros, and -0.0 + 0.0 is +0.0."""
    if jax.process_count() == 1:
        return tree
    from jax.experimental import multihost_utils

    def as_bits(a):  # floats as 32-bit (16-bit) words, which JAX carries without x64
        if not np.issubdtype(a.dtype, np.floating):
            return a
        return np.ascontiguousarray(a).reshape(-1).view(np.uint16 if a.dtype.itemsize == 2 else np.uint32)

    def from_bits(got, like):
        got = np.asarray(got)
        if not np.issubdtype(like.dtype, np.floating):
            return got.astype(like.dtype, copy=False)
        return got.view(like.dtype).reshape(like.shape)

    host = jax.tree_util.tree_map(np.asarray, tree)
    sent = multihost_utils.broadcast_one_to_all(jax.tree_util.tree_map(as_bits, host))
    return jax.tree_util.tree_map(from_bits, sent, host)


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
