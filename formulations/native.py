"""Small hand-written C kernels compiled once into the solver cache and loaded with ctypes.

A kernel repeats a Python float path's operations in the same order, compiled with
`-ffp-contract=off` (no fused multiply-add) and `-fno-builtin` (libm's pow and sqrt, as Python
calls them), so its numbers are bit for bit the Python path's. The library's name carries a hash
of the source and flags; sweep workers that build at once rename their results atomically.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
from pathlib import Path

CFLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-ffp-contract=off")
"""The flags of every kernel (`compile_kernel` adds its own, e.g. -fno-builtin)."""


def kernel_path(stem: str, source: str, cflags: tuple[str, ...], cache_dir: Path | None = None) -> Path:
    """Where the kernel `stem` of this source and these flags lives in the cache."""
    from .codegen import default_cache_dir
    key = hashlib.sha256((source + " ".join(cflags)).encode()).hexdigest()[:16]
    return Path(cache_dir or default_cache_dir()) / f"{stem}_{key}.so"


def compile_kernel(stem: str, source: str, cflags: tuple[str, ...] = CFLAGS,
                   cache_dir: Path | None = None) -> Path:
    """Compile `source` into the cache (once per source and flags); RuntimeError if it cannot."""
    from .codegen import CodegenError, compiler
    so = kernel_path(stem, source, cflags, cache_dir)
    if so.is_file():
        return so
    so.parent.mkdir(parents=True, exist_ok=True)
    c_path = so.with_suffix(f".{os.getpid()}.c")
    tmp = so.with_suffix(f".{os.getpid()}.tmp.so")
    try:
        c_path.write_text(source)
        cc = compiler()
        proc = subprocess.run([cc, *cflags, str(c_path), "-o", str(tmp), "-lm"], capture_output=True,
                              text=True, timeout=120)
        if proc.returncode != 0:
            raise RuntimeError(f"{stem}: {cc} failed: {proc.stderr.strip()[:200]}")
        os.replace(tmp, so)
    except (OSError, subprocess.TimeoutExpired, CodegenError) as exc:
        raise RuntimeError(f"{stem}: cannot compile ({exc})") from None
    finally:
        c_path.unlink(missing_ok=True)
        tmp.unlink(missing_ok=True)
    return so


_loaded: dict[str, object] = {}


def load_kernel(stem: str, source: str, cflags: tuple[str, ...], symbol: str, argtypes: list,
                env_switch: str):
    """The kernel's C function `symbol` (ctypes, returning int), or None when the environment
    variable `env_switch` is "0" or the kernel cannot be built or loaded (the Python path then
    serves, with the same results). Built and loaded once per process."""
    if stem not in _loaded:
        fn = None
        if os.environ.get(env_switch, "1") != "0":
            try:
                lib = ctypes.CDLL(str(compile_kernel(stem, source, cflags)))
                fn = getattr(lib, symbol)
                fn.restype = ctypes.c_int
                fn.argtypes = argtypes
                _libraries[stem] = lib
            except (RuntimeError, OSError, AttributeError):
                fn = None
        _loaded[stem] = fn
    return _loaded[stem]


_libraries: dict[str, ctypes.CDLL] = {}


def loaded_library(stem: str) -> ctypes.CDLL | None:
    """The library `load_kernel` loaded for `stem` in this process (its other functions), or None."""
    return _libraries.get(stem)
