"""Run and study folders: one writer each, and files written whole.

    with hold(out_dir, "vsloco sim"):       # FolderBusy (one line) if a live process holds it
        write_atomic(out_dir / "summary.json", text)

The lock is the file LOCK_NAME in the folder, locked with flock(2) for as long as its owner
holds it, and naming the owner (pid, host, command). The kernel drops a flock when the last
process holding it ends, however it ends, so a lock file left by a process that died is taken
over (said in one line). Holding is re-entrant within one process (the CLI holds a run folder,
the runner holds it again). Temporary files are named per process and call
(`.NAME.PID.RANDOM.tmp`), so two processes never write through one temporary name.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import BinaryIO, Callable, Iterator

LOCK_NAME = ".vsloco.lock"


class FolderBusy(RuntimeError):
    """Another live process writes into the folder; the message is one line naming it."""


_HELD: dict[tuple[int, str], int] = {}
"""(pid, real path) -> lock fd: the folders this process holds (a forked child holds none)."""


def _say(line: str) -> None:
    print(line, file=sys.stderr)


@contextlib.contextmanager
def hold(folder: Path | str, command: str, say: Callable[[str], None] = _say) -> Iterator[Path]:
    """Hold `folder` (created if missing) as its only writer while the block runs; FolderBusy
    if another live process holds it. `command` names this owner in a refusal; `say` gets the
    line said when a dead owner's lock is taken over."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    key = (os.getpid(), os.path.realpath(folder))
    if key in _HELD:  # this process holds it already: the outer hold releases it
        yield folder
        return
    fd = _HELD[key] = _acquire(folder, command, say)
    try:
        yield folder
    finally:
        del _HELD[key]
        _release(folder / LOCK_NAME, fd)


def owner_text(owner: dict) -> str:
    """'vsloco sim (pid 123 on host)' from a lock file's contents."""
    return f"{owner.get('command') or 'a process'} (pid {owner.get('pid', '?')} on {owner.get('host', '?')})"


def _holder_text(owner: dict) -> str:
    """Who holds a lock: its owner, or the processes it left behind (it ended, its children did not)."""
    pid = owner.get("pid")
    if owner.get("host") == socket.gethostname() and isinstance(pid, int) and not _alive(pid):
        return f"processes left behind by {owner_text(owner)}, which has ended"
    return owner_text(owner)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _read(fd: int) -> dict:
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode("utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _read_owner(fd: int, wait_s: float = 1.0) -> dict:
    """The lock file's owner; an owner that has just locked it writes its name right after, so
    an empty file is read again for up to `wait_s`."""
    deadline = time.monotonic() + wait_s
    owner = _read(fd)
    while not owner and time.monotonic() < deadline:
        time.sleep(0.02)
        owner = _read(fd)
    return owner


def _acquire(folder: Path, command: str, say: Callable[[str], None]) -> int:
    path = folder / LOCK_NAME
    for _ in range(20):
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = _read_owner(fd)
            os.close(fd)
            raise FolderBusy(f"{folder}: in use by {_holder_text(owner)}; wait for it to end or "
                             f"choose another folder") from None
        except OSError as exc:
            if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP):
                os.close(fd)
                raise
            say(f"vsloco: {folder}: this file system cannot lock files ({exc.strerror}); a second "
                f"writer would not be refused")
            return fd
        except BaseException:
            os.close(fd)
            raise
        try:  # the file locked must still be the one at the path (an owner that ends unlinks it)
            same = os.path.samestat(os.stat(path), os.fstat(fd))
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            continue
        previous = _read(fd)
        if previous:  # an owner that ended without releasing: the kernel dropped its flock
            say(f"vsloco: {folder}: taking over the lock left by {owner_text(previous)}, "
                f"which ended without releasing it")
        mine = json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "command": command,
                           "since": time.strftime("%Y-%m-%dT%H:%M:%S%z")}).encode("utf-8")
        os.ftruncate(fd, 0)
        os.pwrite(fd, mine, 0)
        return fd
    raise FolderBusy(f"{folder}: its lock file {LOCK_NAME} keeps changing; choose another folder")


def _release(path: Path, fd: int) -> None:
    try:
        if os.path.samestat(os.stat(path), os.fstat(fd)):
            os.unlink(path)  # unlinked while still locked: a waiting process sees it gone and retries
    except OSError:
        pass
    finally:
        os.close(fd)


# --------------------------------------------------------------------------- whole files


@contextlib.contextmanager
def atomic_file(path: Path | str) -> Iterator[BinaryIO]:
    """A binary file that becomes `path` when the block ends without an exception: written
    through a temporary file of this process in the same folder, then renamed, so a reader
    sees the old file or the whole new one. Nothing is left behind when the block raises."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_atomic(path: Path | str, data: bytes | str) -> Path:
    """Write `data` (text as UTF-8) to `path` whole (`atomic_file`)."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with atomic_file(path) as f:
        f.write(raw)
    return Path(path)
