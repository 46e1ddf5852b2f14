"""Ctrl-C and SIGTERM on the command line: the package's only signal handlers and hooks.

* :func:`interrupts` (around every command, entered by :func:`mjx_imitation.cli.main`): SIGINT
  raises KeyboardInterrupt in the main thread, which ``main`` prints as the one line
  ``interrupted`` (exit code 130).
* :func:`terminations` (around ``train``): SIGTERM raises :class:`Terminated`, a KeyboardInterrupt,
  so train saves the run as it does for Ctrl-C (exit code 143); a second SIGTERM during that save
  is ignored. A SIGINT that the process inherited ignored (a job started with ``cmd &`` in a
  script, which ``timeout -s INT`` then signals) is taken as Ctrl-C there too.

Neither exception is raised while the main thread runs code that must not be cut or where Python
cannot deliver it; the signal is delivered again 20 ms later, until the main thread is out of it:

* a native extension's initialisation (jaxlib's, while JAX loads): cut half-way, it crashes the
  interpreter (SIGSEGV, SIGABRT) instead of ending the command;
* the import machinery itself (its module locks and their weakref callbacks), where an exception
  is dropped or leaves a lock held; an import's module code (a .py file) is cut as any code is,
  unless it waits for a child process (glfw probes its library so while MuJoCo imports): cut,
  the child is left reading a closed pipe and prints its own traceback;
* a garbage-collector callback or a finalizer (``__del__``): Python prints the exception as
  "ignored" and runs on;
* a function its module lists in ``UNINTERRUPTIBLE`` (``rundir.checkpoints``: the checkpoint
  write, which leaves a half-made step when cut).

A KeyboardInterrupt that Python still reports through ``sys.unraisablehook`` (a callback of a
kind not listed) is delivered again the same way instead of being printed. A signal still waiting
when the block ends is raised then. The handlers are installed only in the main thread and put
back when the block ends.
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
import threading
import time
from typing import Callable

__all__ = ["Terminated", "after_interrupt", "interrupts", "must_wait", "terminations"]

RETRY_S = 0.02  # how soon a signal that had to wait is delivered again

# Modules whose functions listed in UNINTERRUPTIBLE a signal waits for (looked up when a signal
# comes, so that importing the command line does not import them).
_DECLARING = ("mjx_imitation.rundir.checkpoints",)
_IMPORT_MACHINERY = frozenset({"importlib._bootstrap", "importlib._bootstrap_external"})


def _native_init_codes() -> set:
    """The code of the import steps that run a native extension's initialisation."""
    loader = getattr(sys.modules.get("_frozen_importlib_external"), "ExtensionFileLoader", None)
    return {getattr(loader, name).__code__ for name in ("create_module", "exec_module")} if loader else set()


class Terminated(KeyboardInterrupt):
    """SIGTERM during ``train`` (a scheduler, ``docker stop``): saved as Ctrl-C is, then raised."""


def _uninterruptible_codes() -> set:
    codes = set()
    for name in _DECLARING:
        module = sys.modules.get(name)
        for fn in getattr(module, "UNINTERRUPTIBLE", ()):
            codes.add(getattr(fn, "__code__", None))
    return codes - {None}


def _child_process_codes() -> set:
    """The code of subprocess.Popen's start and waits (when subprocess is loaded)."""
    popen = getattr(sys.modules.get("subprocess"), "Popen", None)
    return {getattr(popen, name).__code__ for name in ("__init__", "communicate", "wait")} if popen else set()


def must_wait(frame) -> bool:
    """Whether a signal arriving at ``frame`` (the main thread's) must wait: the frame is the
    import machinery's, or it or one it was called from initialises a native extension, runs a gc
    callback or a finalizer, runs a function listed in an ``UNINTERRUPTIBLE``, or waits for a
    child process inside an import (module docstring)."""
    if frame is not None and frame.f_globals.get("__name__") in _IMPORT_MACHINERY:
        return True
    codes = ({getattr(cb, "__code__", None) for cb in gc.callbacks} | _uninterruptible_codes()
             | _native_init_codes())
    children = _child_process_codes()
    in_child_wait = False
    while frame is not None:
        if frame.f_code in codes or frame.f_code.co_name == "__del__":
            return True
        in_child_wait = in_child_wait or frame.f_code in children
        if in_child_wait and frame.f_globals.get("__name__") in _IMPORT_MACHINERY:
            return True
        frame = frame.f_back
    return False


class _Redelivery:
    """Sends a signal that had to wait to this process again, RETRY_S later, at most one pending
    per signal; nothing once stopped. The lock is re-entrant: a signal handler can run inside
    :meth:`later` or :meth:`stop` of the main thread (while a timer thread starts, say)."""

    def __init__(self):
        self._lock = threading.RLock()
        self._timers: dict[int, threading.Timer] = {}
        self._active = True

    def later(self, signum: int) -> None:
        with self._lock:
            if self._active and signum not in self._timers:
                timer = threading.Timer(RETRY_S, self._fire, (signum,))
                timer.daemon = True
                self._timers[signum] = timer
                timer.start()

    def _fire(self, signum: int) -> None:
        with self._lock:
            self._timers.pop(signum, None)
            if self._active:  # under the lock: stop() cannot come between the check and the kill
                os.kill(os.getpid(), signum)

    def stop(self) -> list[int]:
        """No more deliveries; returns the signals still waiting for one."""
        with self._lock:
            self._active = False
            for timer in self._timers.values():
                timer.cancel()
            waiting = list(self._timers)
            self._timers.clear()
            return waiting


def _checkpoint() -> None:
    """A Python-level call: CPython runs the handlers of signals that already came at a call's
    start, so those run here, while this module's handlers are still in place."""


@contextlib.contextmanager
def _raising(raises: dict):
    """For the block (main thread only): each signal in ``raises`` (signum -> exception class)
    raises its exception in the main thread, or waits (:func:`must_wait`)."""
    # None: a handler installed outside Python, which could not be put back
    raises = {s: e for s, e in raises.items() if signal.getsignal(s) is not None}
    if threading.current_thread() is not threading.main_thread() or not raises:
        yield
        return
    redelivery = _Redelivery()

    def handler(signum, frame):
        if must_wait(frame):
            redelivery.later(signum)
            return
        if signum == signal.SIGTERM:  # once: a second SIGTERM while the run is saved is ignored
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
        exc = raises[signum](f"signal {signum} ({signal.Signals(signum).name})")
        exc.signum = signum
        raise exc

    previous_hook = sys.unraisablehook

    def hook(unraisable):
        signum = getattr(unraisable.exc_value, "signum", None)
        if signum in raises:
            redelivery.later(signum)  # Python dropped it (a callback): deliver it again
        else:
            previous_hook(unraisable)

    previous = {s: signal.signal(s, handler) for s in raises}
    sys.unraisablehook = hook
    try:
        yield
    finally:
        waiting = redelivery.stop()
        try:
            _checkpoint()  # a signal that already came raises here, and the handlers still go back
        finally:
            for s, h in previous.items():
                signal.signal(s, h)
            sys.unraisablehook = previous_hook
        for signum in waiting:  # it came while the block's last step could not be cut: raised now
            raise raises[signum](f"signal {signum} ({signal.Signals(signum).name})")


def interrupts():
    """SIGINT raises KeyboardInterrupt for the block, where Python's own handler is in place
    (elsewhere the handler that is there stays: a caller's, or an inherited SIG_IGN)."""
    take = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    return _raising({signal.SIGINT: KeyboardInterrupt} if take else {})


def terminations():
    """SIGTERM raises :class:`Terminated` for the block, and an inherited-ignored SIGINT raises
    KeyboardInterrupt (module docstring)."""
    raises = {signal.SIGTERM: Terminated}
    if signal.getsignal(signal.SIGINT) in (signal.SIG_IGN, signal.default_int_handler):
        raises[signal.SIGINT] = KeyboardInterrupt
    return _raising(raises)


def after_interrupt(own_process: bool) -> None:
    """What :func:`mjx_imitation.cli.main` does once a command has ended by Ctrl-C, before it
    says so.

    CPython marks a KeyboardInterrupt that leaves code run from a string (``eval``/``exec``:
    namedtuple and dataclasses build their methods so while modules import) as unhandled, even
    when a caller catches it later, and ``python -m`` then ends the process by SIGINT (status -2)
    instead of with the exit code main returns; running a string that raises nothing clears the
    mark. ``own_process`` (main runs the process's own command line): a second Ctrl-C while the
    interpreter shuts down (seconds, once JAX is loaded) is ignored, so that it neither prints a
    traceback nor changes the exit code after ``interrupted`` was said.
    """
    exec("")  # noqa: S102  (clears the mark; the string is empty)
    if own_process and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def hold_until_interrupted(served: dict, say: Callable[[str], None], *, what: str = "the recording",
                           sleep: Callable[[float], None] = time.sleep) -> None:
    """Keep a served recording up until Ctrl-C (or SIGTERM), after saying where to watch it.

    In the main thread, SIGINT raises KeyboardInterrupt and SIGINT / SIGTERM are unblocked for
    the wait, also where the process inherited them ignored or blocked; both are put back after.

    ``say`` gets one line (the CLI prints it on stderr); returns normally on the interrupt, so the
    caller closes the stream and keeps its .rrd. ``sleep`` is the wait between checks (tests pass
    one that interrupts).
    """
    from mjx_imitation.viz import sinks  # rerun's helpers: only when a recording is served

    say(sinks.serving_line(served, what) + "; Ctrl-C to stop")
    main = threading.current_thread() is threading.main_thread()  # where Python runs handlers
    old = old_int = old_mask = None
    if main:
        def handler(signum, frame):
            raise KeyboardInterrupt(f"signal {signum}")

        old = signal.signal(signal.SIGTERM, handler)
        old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        if main:
            # Ctrl-C must reach this loop even where the process was started with SIGINT ignored
            # or blocked (a background job of a script, a parent whose native threads block it:
            # the disposition and the mask are inherited), or the server would never stop; a
            # signal already pending is delivered here, inside the try.
            old_mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
        while True:
            sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        if old_mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        if old_int is not None:
            signal.signal(signal.SIGINT, old_int)
        if old is not None:
            signal.signal(signal.SIGTERM, old)
