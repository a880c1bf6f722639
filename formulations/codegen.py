"""Generate C from a formulation's casadi.Function, compile it, cache it, load it.

Three visible steps, each a function:

* :func:`generate` (casadi CodeGenerator) -> ``<name>.c``
* :func:`compile_shared` (the system C compiler, against the solver library inside the casadi
  wheel: ``libdaqp.so`` / ``libosqp.so``; qrqp needs none) -> ``<name>.so``
* :func:`load` (``casadi.external``) -> a Function with the same named inputs and outputs.

:func:`get_solver` chains them with a cache keyed by a hash of (formulation name, params
repr, solver, solver options, casadi version, source text of the formulation's modules and of
this file). When no generated library can be had (a solver whose casadi interface cannot be
code-generated, no compiler, a compile error, ``build=False`` and an empty cache) it warns
ONCE per formulation and reason and returns the interpreted Function: never silently.
Errors of the three steps themselves raise :class:`CodegenError` with one line. A cached
library is checked before it is loaded and rebuilt when damaged, as the hand-written kernels
are (`formulations.native`: one loader for both).

Default cache directory: ``$VSLOCO_CACHE`` or ``~/.cache/vsloco`` (never inside the repo).
"""
from __future__ import annotations

import hashlib
import inspect
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path
from types import ModuleType

import casadi as ca

from .native import LibraryError, default_cache_dir, ensure, install, library_problem, temp_name
from .qp_build import CODEGEN_SOLVERS

# Link flags of the solver libraries that ship in the casadi wheel.
_SOLVER_LIBS = {"daqp": ["-ldaqp"], "osqp": ["-losqp"], "qrqp": []}
# -O3: the IK cascade's solve takes 10 to 12% less than at -O2 in the closed loop, with the
# same outputs (no reassociation without -ffast-math, no fused multiply-add on baseline x86-64).
_CFLAGS = ["-O3", "-fPIC", "-shared", "-std=c99"]


class CodegenError(RuntimeError):
    """Generation, compilation or loading failed (one-line message)."""


class CodegenFallbackWarning(UserWarning):
    """A formulation runs on its interpreted casadi Function instead of generated C."""


def casadi_dir() -> Path:
    return Path(ca.__file__).resolve().parent


def generate(fun: ca.Function, out_dir: Path, file_stem: str | None = None) -> Path:
    """Write C code for ``fun`` (with its embedded solver) into ``out_dir``; returns the .c path."""
    out_dir = Path(out_dir)
    stem = file_stem or fun.name()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        cg = ca.CodeGenerator(stem + ".c", {"with_header": False, "casadi_real": "double"})
        cg.add(fun)
        with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
            written = Path(cg.generate(str(tmp) + os.sep))
            target = out_dir / written.name
            os.replace(written, target)
    except (RuntimeError, OSError) as exc:
        raise CodegenError(f"generate {fun.name()}: {str(exc).splitlines()[-1] if str(exc) else exc}") from exc
    return target


def compiler() -> str:
    """The C compiler: $CC, else cc, else gcc; CodegenError if none is on PATH."""
    for cand in (os.environ.get("CC"), "cc", "gcc"):
        if cand and shutil.which(cand):
            return cand
    raise CodegenError("no C compiler found (looked for $CC, cc, gcc); install one or set CC")


def compile_shared(c_path: Path, plugin: str) -> Path:
    """Compile ``c_path`` into a shared library next to it, linked to the wheel's ``plugin``."""
    c_path = Path(c_path)
    if plugin not in _SOLVER_LIBS:
        raise CodegenError(f"compile {c_path.name}: solver {plugin!r} cannot be code-generated "
                           f"(use one of {', '.join(_SOLVER_LIBS)})")
    if not c_path.is_file():
        raise CodegenError(f"compile: no such file {c_path}")
    cc = compiler()
    cdir = casadi_dir()
    so_path = c_path.with_suffix(".so")
    tmp_so = temp_name(so_path, ".tmp.so")  # unique per process and call
    cmd = [cc, *_CFLAGS, str(c_path), "-o", str(tmp_so), f"-I{cdir / 'include'}"]
    if plugin == "osqp":
        cmd.append(f"-I{cdir / 'include' / 'osqp'}")
    if _SOLVER_LIBS[plugin]:
        cmd += [f"-L{cdir}", *_SOLVER_LIBS[plugin], f"-Wl,-rpath,{cdir}"]
    cmd.append("-lm")
    log_path = c_path.with_suffix(".log")
    timeout = float(os.environ.get("VSLOCO_CC_TIMEOUT", "900"))
    try:
        # own session, so a timeout can stop the compiler's children (cc1) too
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
    except OSError as exc:
        raise CodegenError(f"compile {c_path.name}: {cc} could not run ({exc})") from exc
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        tmp_so.unlink(missing_ok=True)
        raise CodegenError(f"compile {c_path.name}: {cc} took more than {timeout:g} s "
                           f"(VSLOCO_CC_TIMEOUT)") from None
    except BaseException:  # a signal (Interrupted): the compiler, in its own session, goes too
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        tmp_so.unlink(missing_ok=True)
        raise
    log_path.write_text(" ".join(cmd) + "\n" + out + err)
    if proc.returncode != 0:
        first = next((ln for ln in err.splitlines() if "error" in ln.lower()),
                     err.strip().splitlines()[0] if err.strip() else "unknown error")
        tmp_so.unlink(missing_ok=True)
        raise CodegenError(f"compile {c_path.name} failed: {first.strip()} (log: {log_path})")
    try:
        install(tmp_so, so_path)  # renamed into place, its size and sha256 recorded
    except OSError as exc:
        tmp_so.unlink(missing_ok=True)
        raise CodegenError(f"compile {c_path.name}: cannot install {so_path} ({exc.strerror or exc})") from None
    return so_path


def load(so_path: Path, name: str) -> ca.Function:
    """casadi.external(name, so_path) with a one-line CodegenError on failure."""
    so_path = Path(so_path)
    if not so_path.is_file():
        raise CodegenError(f"load {name}: no such library {so_path}")
    problem = library_problem(so_path)
    if problem:
        raise CodegenError(f"load {name}: {so_path} is {problem}")
    try:
        return ca.external(name, str(so_path))
    except RuntimeError as exc:
        raise CodegenError(f"load {name} from {so_path}: {str(exc).splitlines()[-1]}") from exc


def _formulation(formulation) -> ModuleType:
    if isinstance(formulation, str):
        from .registry import get
        return get(formulation)
    return formulation


def _source_modules(module: ModuleType) -> list[ModuleType]:
    """The module, the vsloco.formulations modules it imports, and this file."""
    deps = {module.__name__: module, __name__: sys.modules[__name__]}
    for val in vars(module).values():
        if isinstance(val, ModuleType) and val.__name__.startswith("vsloco.formulations"):
            deps[val.__name__] = val
    for dep in list(deps.values()):
        for val in vars(dep).values():
            if isinstance(val, ModuleType) and val.__name__.startswith("vsloco.formulations"):
                deps.setdefault(val.__name__, val)
    return [deps[k] for k in sorted(deps)]


def cache_key(formulation, params, solver: str = "daqp", solver_options: dict | None = None) -> str:
    """sha256 over (name, params repr, solver, options, casadi version, module sources)."""
    module = _formulation(formulation)
    h = hashlib.sha256()
    for part in (module.NAME, repr(params), solver, repr(sorted((solver_options or {}).items())),
                 ca.__version__):
        h.update(part.encode())
        h.update(b"\0")
    for mod in _source_modules(module):
        h.update(inspect.getsource(mod).encode())
    return h.hexdigest()


def library_path(formulation, params, solver: str = "daqp", solver_options: dict | None = None,
                 cache_dir: Path | None = None) -> Path:
    """Where the cached shared library of this formulation/params/solver lives."""
    module = _formulation(formulation)
    key = cache_key(module, params, solver, solver_options)[:16]
    return Path(cache_dir or default_cache_dir()) / f"{module.NAME}_{solver}_{key}.so"


def build_library(formulation, params=None, solver: str = "daqp", solver_options: dict | None = None,
                  cache_dir: Path | None = None, log=print, force: bool = False) -> Path:
    """Generate and compile (unless cached); prints the generate and build steps with paths."""
    module = _formulation(formulation)
    params = params if params is not None else module.Params()
    so = library_path(module, params, solver, solver_options, cache_dir)
    if not force:
        problem = library_problem(so)
        if problem is None:
            log(f"[{module.NAME}] cached: {so}")
            return so
        if problem != "missing":
            log(f"[{module.NAME}] cached {so} is {problem}: rebuilding it")
    if solver not in CODEGEN_SOLVERS:
        raise CodegenError(f"{module.NAME}: solver {solver!r} cannot be code-generated "
                           f"(use one of {', '.join(CODEGEN_SOLVERS)})")
    fun = module.build(params, solver=solver, solver_options=solver_options)
    c_path = generate(fun, so.parent, file_stem=so.stem)
    log(f"[{module.NAME}] generate: {c_path}")
    out = compile_shared(c_path, solver)
    log(f"[{module.NAME}] build: {out}")
    return out


_WARNED: set[tuple[str, str]] = set()


def _warn_once(name: str, reason: str) -> None:
    key = (name, reason)
    if key in _WARNED:
        return
    _WARNED.add(key)
    warnings.warn(f"{name}: using the interpreted casadi Function, not generated C: {reason}",
                  CodegenFallbackWarning, stacklevel=3)


def get_solver(formulation, params=None, cache_dir: Path | None = None, *, solver: str = "daqp",
               solver_options: dict | None = None, build: bool = True, log=print):
    """(Function, kind) for a formulation: kind "generated" (loaded from the cache, generated
    and compiled first when missing and ``build``) or "interpreted" (with a one-time warning)."""
    module = _formulation(formulation)
    params = params if params is not None else module.Params()
    if solver not in CODEGEN_SOLVERS:
        _warn_once(module.NAME, f"solver {solver!r} cannot be code-generated")
        return module.build(params, solver=solver, solver_options=solver_options), "interpreted"
    so = library_path(module, params, solver, solver_options, cache_dir)
    try:  # checked before it is loaded; a damaged cache entry is rebuilt (formulations.native)
        ensure(so, lambda: build_library(module, params, solver, solver_options, cache_dir, log=log,
                                         force=True), module.NAME, log=log, may_build=build)
        fun = load(so, module.NAME)
        log(f"[{module.NAME}] load: {so}")
        return fun, "generated"
    except (LibraryError, CodegenError, OSError) as exc:  # OSError: an unwritable or unreadable cache
        _warn_once(module.NAME, " ".join(str(exc).split()))
        return module.build(params, solver=solver, solver_options=solver_options), "interpreted"
