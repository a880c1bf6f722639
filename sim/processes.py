"""Signals and child processes: a signal to a parent ends its whole tree.

The policy, in one place (the runner, the sweep's workers, the GIF's process and the CLI use it):
- `Signals`: while entered (in the main thread), the first SIGINT or SIGTERM raises
  `Interrupted(signum)` at once, or with `defer` only records it in `signum`, for the code to
  stop where it chooses (the run loop stops at its next physics step). Every later signal is
  ignored until the outermost `Signals` exits, so the clean-up after the first one (stopping
  children, saving a log) is never cut short and never ends in a traceback; nested uses share
  that state.
- `exit_status(exc)`: 128 + the signal's number (Ctrl-C 130, SIGTERM 143).
- `start_child(ctx, target, args)`: a multiprocessing child that the kernel signals when its
  parent dies, however the parent dies (Linux `PR_SET_PDEATHSIG`), so no child outlives its
  parent; it starts with the default handlers and no inherited signal state.
- `stop(procs)`: SIGTERM to each live child, a grace period for it to end (a run saves its
  partial log), then SIGKILL; every child is reaped.
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Iterable

SIGNALS = (signal.SIGINT, signal.SIGTERM)
PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal the kernel sends this process when its parent thread ends."""

_tree = {"depth": 0, "first": 0}
"""Entered `Signals` contexts of this process, and the first signal they received (0: none)."""


class Interrupted(KeyboardInterrupt):
    """Stopped by a signal (SIGINT or SIGTERM); `signum` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def exit_status(exc: BaseException) -> int:
    """130 for Ctrl-C (a KeyboardInterrupt without a signal), 128 + signum for `Interrupted`."""
    signum = getattr(exc, "signum", None)
    return 128 + (signum if isinstance(signum, int) else int(signal.SIGINT))


class Signals:
    """SIGINT and SIGTERM handled as the module says while entered; outside the main thread a
    no-op (Python delivers signals to the main thread only)."""

    def __init__(self, defer: bool = False) -> None:
        self.defer = defer
        self.signum = 0
        self._old: dict = {}

    def _handle(self, signum, frame) -> None:
        if _tree["first"]:
            return  # the first one is being handled
        _tree["first"] = self.signum = signum
        if not self.defer:
            raise Interrupted(signum)

    def __enter__(self) -> "Signals":
        if threading.current_thread() is threading.main_thread():
            self._old = {s: signal.signal(s, self._handle) for s in SIGNALS}
            _tree["depth"] += 1
        return self

    def __exit__(self, *exc) -> None:
        if not self._old:
            return
        for s, handler in self._old.items():
            signal.signal(s, handler)
        self._old = {}
        _tree["depth"] -= 1
        if _tree["depth"] <= 0:
            _tree.update(depth=0, first=0)


def die_with_parent(signum: int = signal.SIGTERM) -> None:
    """Ask the kernel to send `signum` to this process when its parent ends (Linux only; a no-op
    elsewhere)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signum), 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _child_main(parent: int, death_signal: int, target: Callable, args: tuple) -> None:
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _tree.update(depth=0, first=0)
    die_with_parent(death_signal)
    if os.getppid() != parent:  # the parent ended before the request was made
        os._exit(128 + death_signal)
    target(*args)


def start_child(ctx: Any, target: Callable, args: tuple = (), name: str | None = None,
                death_signal: int = signal.SIGTERM):
    """Start `target(*args)` in a daemonic process of the multiprocessing context `ctx` that
    gets `death_signal` when this process ends; returns the started Process."""
    proc = ctx.Process(target=_child_main, args=(os.getpid(), int(death_signal), target, args),
                       daemon=True, name=name)
    proc.start()
    return proc


def stop(procs: Iterable[Any], grace_s: float = 5.0) -> None:
    """End the multiprocessing children `procs`: SIGTERM, up to `grace_s` s for all of them to
    end, then SIGKILL for those left; all reaped."""
    procs = list(procs)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    deadline = time.monotonic() + grace_s
    for proc in procs:
        proc.join(timeout=max(0.0, deadline - time.monotonic()))
    for proc in procs:
        if proc.is_alive():
            proc.kill()
            proc.join()
