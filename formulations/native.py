"""Native libraries in the solver cache: built once, checked before every load, then loaded.

Two kinds share this loader: the generated solvers (`formulations.codegen`, loaded with
casadi.external) and the small hand-written C kernels (`sim.physics_native`,
`sim.contact_native`, `controller.stiffness_native`, loaded with ctypes by `load_kernel`).

Loading a damaged library can kill the process where no exception can catch it (a truncated
file's pages past its end raise SIGBUS when the loader touches them), so nothing is loaded
unchecked. Every build writes its library under a name unique to the process, renames it into
place and records its size and sha256 beside it (`<name>.so.sha256`, also renamed into place).
`library_problem` accepts a file only if it is a complete ELF shared library for this machine
whose bytes are the recorded ones. `ensure` rebuilds anything else (truncated, empty, random
bytes, another library copied over it, no record) and says so in one line; a rebuild that fails
is a `LibraryError` (one line), on which the callers fall back to their interpreted path.

A kernel repeats a Python float path's operations in the same order, compiled with
`-ffp-contract=off` (no fused multiply-add) and `-fno-builtin` (libm's pow and sqrt, as Python
calls them), so its numbers are bit for bit the Python path's. The library's name carries a hash
of the source and flags.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import secrets
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Callable

CFLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-ffp-contract=off")
"""The flags of every kernel (`compile_kernel` adds its own, e.g. -fno-builtin)."""

RECORD_SUFFIX = ".sha256"
"""The record of a library's size and sha256 sits beside it: `<name>.so` + this suffix."""


class LibraryError(RuntimeError):
    """A native library cannot be built or is not usable (one-line message)."""


def temp_name(path: Path, suffix: str = ".tmp") -> Path:
    """A name beside `path` that no other process or call uses (pid and a random token)."""
    return path.with_name(f"{path.name}.{os.getpid()}.{secrets.token_hex(4)}{suffix}")


def _elf_machine(path: Path) -> int | None:
    try:
        with open(path, "rb") as fh:
            head = fh.read(20)
    except OSError:
        return None
    if len(head) < 20 or head[:4] != b"\x7fELF":
        return None
    return struct.unpack_from("<H" if head[5] == 1 else ">H", head, 18)[0]


def elf_problem(data: bytes) -> str | None:
    """Why `data` cannot be a complete shared library for this machine, or None: an ELF header,
    the machine of the running Python, every program segment and the section table inside."""
    if not data:
        return "empty"
    if len(data) < 64 or data[:4] != b"\x7fELF" or data[4] != 2:
        return "not a 64-bit ELF shared library"
    end = "<" if data[5] == 1 else ">"
    machine = struct.unpack_from(end + "H", data, 18)[0]
    host = _elf_machine(Path(sys.executable).resolve())
    if host is not None and machine != host:
        return f"built for another machine (ELF machine {machine}, this one {host})"
    phoff, shoff = struct.unpack_from(end + "QQ", data, 32)
    phentsize, phnum, shentsize, shnum = struct.unpack_from(end + "HHHH", data, 54)
    if shoff + shnum * shentsize > len(data) or phoff + phnum * phentsize > len(data):
        return f"truncated ({len(data)} bytes)"
    for i in range(phnum):
        if phoff + i * phentsize + 56 > len(data):
            return f"truncated ({len(data)} bytes)"
        _type, _flags, offset, _vaddr, _paddr, filesz = struct.unpack_from(end + "IIQQQQ", data, phoff + i * phentsize)
        if offset + filesz > len(data):
            return f"truncated ({len(data)} bytes, a segment ends at {offset + filesz})"
    return None


def _record_path(so: Path) -> Path:
    return so.with_name(so.name + RECORD_SUFFIX)


def _record_of(data: bytes) -> str:
    return f"{len(data)} {hashlib.sha256(data).hexdigest()}\n"


def library_problem(so: Path) -> str | None:
    """Why `so` must not be loaded, or None: not a complete ELF library for this machine
    (`elf_problem`), no record of its build, or bytes other than the recorded ones."""
    so = Path(so)
    try:
        if not so.is_file():
            return "missing" if not so.exists() else "not a regular file"
        data = so.read_bytes()
    except OSError as exc:
        return f"unreadable ({exc.strerror or exc})"
    problem = elf_problem(data)
    if problem:
        return problem
    try:
        recorded = _record_path(so).read_text()
    except (OSError, UnicodeDecodeError):
        return f"without a record of its build ({_record_path(so).name})"
    if recorded != _record_of(data):
        size = recorded.split()[0] if recorded.split() else "?"
        if size != str(len(data)):
            return f"not the library built here ({len(data)} bytes, {size} recorded)"
        return "not the library built here (its sha256 differs from the record)"
    return None


def install(tmp: Path, so: Path) -> Path:
    """Rename the freshly built library `tmp` to `so` and record its size and sha256 (each
    renamed into place, so a reader never sees half a file)."""
    record = _record_of(Path(tmp).read_bytes())
    os.replace(tmp, so)
    rec_tmp = temp_name(_record_path(so))
    try:
        rec_tmp.write_text(record)
        os.replace(rec_tmp, _record_path(so))
    finally:
        rec_tmp.unlink(missing_ok=True)
    return so


def ensure(so: Path, build: Callable[[], object], name: str, log=print, may_build: bool = True) -> Path:
    """`so`, checked (`library_problem`); built when missing, rebuilt when damaged (one line
    through `log`). LibraryError (one line) when it is not usable and may not or cannot be
    built."""
    so = Path(so)
    problem = library_problem(so)
    if problem is None:
        return so
    if not may_build:
        where = f"no generated library {so.name}" if problem == "missing" else f"{so} is {problem}"
        raise LibraryError(f"{where} (run `vsloco generate`)")
    if problem != "missing":
        log(f"[{name}] cached {so} is {problem}: rebuilding it")
    build()
    problem = library_problem(so)
    if problem is not None:
        raise LibraryError(f"{name}: the rebuilt {so} is {problem}")
    return so


def default_cache_dir() -> Path:
    """`$VSLOCO_CACHE`, else ~/.cache/vsloco (never inside the repository)."""
    return Path(os.environ.get("VSLOCO_CACHE") or Path.home() / ".cache" / "vsloco")


def kernel_path(stem: str, source: str, cflags: tuple[str, ...], cache_dir: Path | None = None) -> Path:
    """Where the kernel `stem` of this source and these flags lives in the cache."""
    key = hashlib.sha256((source + " ".join(cflags)).encode()).hexdigest()[:16]
    return Path(cache_dir or default_cache_dir()) / f"{stem}_{key}.so"


def compile_kernel(stem: str, source: str, cflags: tuple[str, ...] = CFLAGS,
                   cache_dir: Path | None = None) -> Path:
    """Compile `source` into the cache (`install`: a name unique to the process, renamed into
    place, recorded); LibraryError (one line) if it cannot. The compiler runs in a private
    folder on fixed file names, so every build of one source gives the same bytes."""
    from .codegen import CodegenError, compiler
    so = kernel_path(stem, source, cflags, cache_dir)
    try:
        so.parent.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(dir=so.parent, prefix=f".{stem}."))
    except OSError as exc:
        raise LibraryError(f"{stem}: cannot write the cache {so.parent} ({exc.strerror or exc})") from None
    try:
        (work / f"{stem}.c").write_text(source)
        cc = compiler()
        proc = subprocess.run([cc, *cflags, f"{stem}.c", "-o", so.name, "-lm"], capture_output=True,
                              text=True, timeout=120, cwd=work)
        if proc.returncode != 0:
            raise LibraryError(f"{stem}: {cc} failed: {' '.join(proc.stderr.split())[:200]}")
        install(work / so.name, so)
    except (OSError, subprocess.TimeoutExpired, CodegenError) as exc:
        raise LibraryError(f"{stem}: cannot compile ({' '.join(str(exc).split())})") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return so


_loaded: dict[str, object] = {}


def load_kernel(stem: str, source: str, cflags: tuple[str, ...], symbol: str, argtypes: list,
                env_switch: str, log=print):
    """The kernel's C function `symbol` (ctypes, returning int), or None when the environment
    variable `env_switch` is "0" or the kernel cannot be had (then one line on stderr says
    why, and the Python path serves, with the same results). The library is checked before it
    is loaded and rebuilt when damaged (`ensure`). Built and loaded once per process."""
    if stem not in _loaded:
        fn = None
        if os.environ.get(env_switch, "1") != "0":
            so = kernel_path(stem, source, cflags)
            try:
                ensure(so, lambda: compile_kernel(stem, source, cflags), stem, log=log)
                lib = ctypes.CDLL(str(so))
                fn = getattr(lib, symbol)
                fn.restype = ctypes.c_int
                fn.argtypes = argtypes
                _libraries[stem] = lib
            except (LibraryError, OSError, AttributeError) as exc:
                print(f"[{stem}] the C kernel is not used, the Python path serves: "
                      f"{' '.join(str(exc).split())}", file=sys.stderr)
                fn = None
        _loaded[stem] = fn
    return _loaded[stem]


_libraries: dict[str, ctypes.CDLL] = {}


def loaded_library(stem: str) -> ctypes.CDLL | None:
    """The library `load_kernel` loaded for `stem` in this process (its other functions), or None."""
    return _libraries.get(stem)
