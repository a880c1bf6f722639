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
- `descendants()`, `kill_left(tree)`: the processes under this one (Linux /proc), and SIGKILL to
  those of them still running, for a library's process tree (a local Ray instance) that its
  own shutdown may leave behind when it was stopped half-way.
- `exit_at_once_on_signals()`: outside every `Signals` (a command starting up), a signal ends
  the process at once with 128 + its number, its output flushed, no traceback;
  `ignore_signals()` once the command is done and the interpreter only has to exit.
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
    """128 + the signal's number: `exc.signum` for `Interrupted`; for a KeyboardInterrupt that a
    library raised in its place (Ray's wait does), the first signal an entered `Signals` got;
    else SIGINT's (130)."""
    signum = getattr(exc, "signum", None)
    if not isinstance(signum, int):
        signum = _tree["first"] or int(signal.SIGINT)
    return 128 + signum


class Signals:
    """SIGINT and SIGTERM handled as the module says while entered; outside the main thread a
    no-op (Python delivers signals to the main thread only)."""

    def __init__(self, defer: bool = False) -> None:
        self.defer = defer
        self.signum = 0
        self._old: dict = {}
        self._pid = os.getpid()

    def _handle(self, signum, frame) -> None:
        if os.getpid() != self._pid:
            # a child forked while this was entered, before its own handlers are set
            # (`start_child`): SIGINT is its parent's to act on, SIGTERM ends it
            if signum != signal.SIGINT:
                os._exit(128 + signum)
            return
        if _tree["first"]:
            return  # the first one is being handled
        _tree["first"] = self.signum = signum
        if not self.defer:
            raise Interrupted(signum)

    def __enter__(self) -> "Signals":
        if threading.current_thread() is threading.main_thread():
            self._pid = os.getpid()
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


def _start_time(pid: int) -> str | None:
    """The start time of `pid` (clock ticks since boot, /proc/PID/stat), None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def descendants(pid: int | None = None) -> dict[int, str]:
    """Every process under `pid` (default: this one), from /proc, as pid -> its start time
    (which tells it from a later process given the same pid); {} where there is no /proc."""
    out: dict[int, str] = {}
    todo = [os.getpid() if pid is None else pid]
    while todo:
        parent = todo.pop()
        try:
            tasks = os.listdir(f"/proc/{parent}/task")
        except OSError:
            continue
        for task in tasks:
            try:
                with open(f"/proc/{parent}/task/{task}/children") as f:
                    kids = [int(k) for k in f.read().split()]
            except (OSError, ValueError):
                continue
            for kid in kids:
                started = _start_time(kid)
                if started is not None and kid not in out:
                    out[kid] = started
                    todo.append(kid)
    return out


def kill_left(tree: dict[int, str]) -> None:
    """SIGKILL each process of `tree` (from `descendants`) that still runs: the same pid with the
    same start time."""
    for pid, started in tree.items():
        if _start_time(pid) == started:
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass


def exit_now(status: int) -> None:
    """End this process at once with `status`, its standard output and error flushed (no
    interpreter shutdown: no atexit handlers, no finalizers)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # a closed pipe: nothing more can be said
            pass
    os._exit(status)


def _exit_now(signum, frame) -> None:
    exit_now(128 + signum)


def exit_at_once_on_signals() -> None:
    """SIGINT and SIGTERM end this process at once (status 128 + signum) wherever no `Signals`
    is entered: for a command-line process, whose `Signals` contexts restore this handler."""
    if threading.current_thread() is threading.main_thread():
        for s in SIGNALS:
            signal.signal(s, _exit_now)


def ignore_signals() -> None:
    """SIGINT and SIGTERM ignored from here on: for a process that is done and exits now (the
    interpreter resets Python handlers to the default while it shuts down, so a late signal
    would otherwise kill it and replace its exit status)."""
    if threading.current_thread() is threading.main_thread():
        for s in SIGNALS:
            signal.signal(s, signal.SIG_IGN)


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


def _child_main(parent: int, death_signal: int, ignore_sigint: bool, target: Callable,
                args: tuple) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN if ignore_sigint else signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _tree.update(depth=0, first=0)
    die_with_parent(death_signal)
    if os.getppid() != parent:  # the parent ended before the request was made
        os._exit(128 + death_signal)
    target(*args)


def start_child(ctx: Any, target: Callable, args: tuple = (), name: str | None = None,
                death_signal: int = signal.SIGTERM, ignore_sigint: bool = False):
    """Start `target(*args)` in a daemonic process of the multiprocessing context `ctx` that
    gets `death_signal` when this process ends; returns the started Process. With
    `ignore_sigint` the child ignores Ctrl-C (the parent decides). Until the child has set its
    own handlers, a signal it gets from the parent's group runs the inherited `Signals` handler,
    which knows it is in a child: SIGINT ignored, SIGTERM ends it, never a traceback. (Blocking
    the signals across the fork instead would send the parent's to another of its threads, where
    CPython 3.11 may never act on them.)"""
    proc = ctx.Process(target=_child_main,
                       args=(os.getpid(), int(death_signal), bool(ignore_sigint), target, args),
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
