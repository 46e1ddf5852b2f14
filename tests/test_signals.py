"""The command line's signal handling (mjx_imitation.cli._signals), in this process: where a
signal waits, that it is delivered again and never lost, that the handlers go back, and CPython's
exit by SIGINT after a KeyboardInterrupt left code run from a string."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import weakref

import numpy as np
import pytest

from mjx_imitation import rundir
from mjx_imitation.cli import _signals


@pytest.fixture
def python_sigint():
    """SIGINT as a terminal leaves it to Python (a test runner's worker may inherit it ignored)."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def _spin(seconds: float) -> None:
    """Python code running (where a signal handler can run) for ``seconds``."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def test_ctrl_c_during_a_checkpoint_save_comes_after_the_save(tmp_path, python_sigint):
    ckpt = rundir.Checkpointer(tmp_path / "checkpoints")
    real_save = ckpt.manager.save
    order = []

    def save_with_a_ctrl_c(*args, **kw):  # the signal comes while orbax writes the step
        os.kill(os.getpid(), signal.SIGINT)
        _spin(0.2)
        order.append("orbax wrote")
        return real_save(*args, **kw)

    ckpt.manager.save = save_with_a_ctrl_c
    tree = {"theta": np.arange(6, dtype=np.float32).reshape(2, 3), "step": np.asarray(1, np.int32)}
    with pytest.raises(KeyboardInterrupt) as raised:
        with _signals.interrupts():
            ckpt.save(1, tree)
            _spin(2.0)  # the signal is delivered again here, or as the save returns
    assert order == ["orbax wrote"]
    tb, codes = raised.tb, set()
    while tb is not None:
        codes.add(tb.tb_frame.f_code)
        tb = tb.tb_next
    assert rundir.Checkpointer.save.__code__ not in codes  # not raised inside the save
    step = tmp_path / "checkpoints" / "1"
    assert (step / rundir.FILES_DIGEST_FILE).is_file() and (step / rundir.DIGEST_FILE).is_file()
    restored = ckpt.restore_intact(1, tree)
    assert np.array_equal(restored["theta"], tree["theta"])
    ckpt.close()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back


def test_a_ctrl_c_that_python_drops_in_a_callback_is_delivered_again(capsys, python_sigint):
    """A KeyboardInterrupt raised inside a weakref callback is "ignored" by Python (printed through
    sys.unraisablehook); here it is not printed, and it is raised again in ordinary code."""

    class Thing:
        pass

    def callback(ref):  # runs when the Thing goes; the handler runs inside it
        os.kill(os.getpid(), signal.SIGINT)
        _spin(0.05)

    thing = Thing()
    ref = weakref.ref(thing, callback)
    where = []
    with pytest.raises(KeyboardInterrupt):
        with _signals.interrupts():
            del thing
            where.append("after the callback")
            _spin(2.0)
    assert ref() is None and where == ["after the callback"]
    assert capsys.readouterr().err == ""


def test_sigterm_raises_terminated_once_and_the_handlers_go_back(python_sigint):
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(_signals.Terminated, match=r"signal 15 \(SIGTERM\)"):
        with _signals.terminations():
            os.kill(os.getpid(), signal.SIGTERM)
            _spin(1.0)
    assert signal.getsignal(signal.SIGTERM) is before
    with _signals.terminations():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            _spin(1.0)
        except _signals.Terminated:
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN  # a second one, during the save
    assert signal.getsignal(signal.SIGTERM) is before


def test_an_inherited_ignored_sigint_is_taken_only_by_terminations():
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with _signals.interrupts():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN  # the command's, not ours
        with pytest.raises(KeyboardInterrupt):
            with _signals.terminations():
                os.kill(os.getpid(), signal.SIGINT)
                _spin(1.0)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)


def test_a_signal_waits_in_the_import_machinery_and_a_finalizer_not_in_module_code(tmp_path):
    import importlib._bootstrap as bootstrap

    frames = {}

    class Finalized:
        def __del__(self):
            frames["finalizer"] = sys._getframe()

    Finalized()
    (tmp_path / "probe_module.py").write_text("import sys\nFRAME = sys._getframe()\n")
    sys.path.insert(0, str(tmp_path))
    try:
        import probe_module  # noqa: F401
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("probe_module", None)
    assert _signals.must_wait(frames["finalizer"])
    module_frame = probe_module.FRAME
    assert not _signals.must_wait(module_frame)  # a .py module's own code is cut as any code is
    machinery = module_frame.f_back
    while machinery is not None and machinery.f_globals.get("__name__") != bootstrap.__name__:
        machinery = machinery.f_back
    assert machinery is not None and _signals.must_wait(machinery)


@pytest.mark.parametrize("cleared, code", [(True, 130), (False, -signal.SIGINT)])
def test_after_interrupt_keeps_the_exit_code_of_python_m(tmp_path, cleared, code):
    """CPython ends ``python -m`` by SIGINT when a KeyboardInterrupt left code run from a string,
    caught or not; after_interrupt clears that, and the process exits with main's code."""
    pkg = tmp_path / "probe_pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "__main__.py").write_text(
        "import sys\n"
        "from mjx_imitation.cli import _signals\n"
        "def stop():\n"
        "    raise KeyboardInterrupt\n"
        "try:\n"
        "    eval('stop()')\n"
        "except KeyboardInterrupt:\n"
        f"    {'_signals.after_interrupt(own_process=False)' if cleared else 'pass'}\n"
        "sys.exit(130)\n")
    proc = subprocess.run([sys.executable, "-m", "probe_pkg"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == code, proc.stderr


def test_a_ctrl_c_still_waiting_when_the_command_ends_is_raised_then(tmp_path, python_sigint):
    """A Ctrl-C during the last checkpoint save of a command that ends right after it."""
    ckpt = rundir.Checkpointer(tmp_path / "checkpoints")
    real_save = ckpt.manager.save

    def save_with_a_ctrl_c(*args, **kw):
        os.kill(os.getpid(), signal.SIGINT)
        _spin(0.1)
        return real_save(*args, **kw)

    ckpt.manager.save = save_with_a_ctrl_c
    tree = {"theta": np.zeros((1, 2), np.float32), "step": np.asarray(1, np.int32)}
    with pytest.raises(KeyboardInterrupt):
        with _signals.interrupts():
            ckpt.save(1, tree)  # the block ends at once: the retry has not come yet
    ckpt.close()
    assert (tmp_path / "checkpoints" / "1" / rundir.DIGEST_FILE).is_file()
