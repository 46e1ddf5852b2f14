"""A run restored in one call: its config, setup, metrics and the state of a checkpoint."""

from __future__ import annotations

import contextlib
import dataclasses


from mjx_imitation.rundir.files import RunDirError
from mjx_imitation.rundir.layout import RunDir, Setup
from mjx_imitation.rundir.metrics import empty_state


@dataclasses.dataclass(frozen=True, eq=False)
class RestoredRun:
    """A run directory restored: setup, the state of one checkpoint and its step."""

    setup: Setup
    state: dict
    step: int

    @property
    def cfg(self):
        return self.setup.cfg

    @property
    def learning_update(self) -> int:
        """The learning update of the restored checkpoint (negative inside the baseline's fit)."""
        return self.setup.learning_update(self.step)


def restore(path, step: int | None = None) -> RestoredRun:
    """Restore a run directory's checkpoint with its config, in one call.

    step None: the newest intact checkpoint (a corrupt newer one is skipped with an InputWarning
    naming it); a given step that is corrupt is a :class:`CorruptCheckpointError`, one that is not
    there a :class:`RunDirError` naming ``DIR/checkpoints/<step>`` and the steps there are. No
    checkpoint at all (step None) is a RunDirError "no checkpoint yet". A read makes nothing (no
    ``DIR/checkpoints`` where there was none).
    """
    rd = RunDir(path)
    setup = Setup.of(rd.read_config())
    # orbax's manager makes its directory: it is opened only where there is one.
    there = rd.checkpoint_dir.is_dir()
    with rd.checkpointer() if there else contextlib.nullcontext() as ckpt:
        available = ckpt.all_steps() if there else []
        if step is not None:
            chosen = int(step)
            if chosen not in available:
                raise RunDirError(rd.checkpoint_dir / str(chosen), "no such checkpoint (the run's "
                                  f"checkpoints: {', '.join(map(str, available)) or 'none'})")
            tree = ckpt.restore_intact(chosen, empty_state(setup))
        elif not available:
            raise RunDirError(rd.path, "no checkpoint yet")
        else:
            chosen, tree, _ = ckpt.restore_latest_intact(empty_state(setup))
    return RestoredRun(setup, tree, chosen)
