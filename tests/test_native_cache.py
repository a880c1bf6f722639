"""Every cached native library is checked before it is loaded (`formulations.native`): the
hand-written C kernels and the generated solvers. A truncated, empty, random or foreign file in
the cache is rebuilt with one line; a rebuild that fails falls back with one line. Each load runs
in a subprocess, so a SIGBUS would fail the test instead of killing pytest."""
import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from vsloco.formulations import codegen, native

KERNELS = {  # module: (stem, source attribute, flags attribute)
    "vsloco.sim.physics_native": "physics_native",
    "vsloco.sim.contact_native": "contact_native",
    "vsloco.controller.stiffness_native": "stiffness_native",
}
DAMAGES = {
    "truncated": lambda good, other: good[: len(good) // 2],
    "empty": lambda good, other: b"",
    "random": lambda good, other: os.urandom(len(good)),
    "foreign": lambda good, other: other,  # another kernel's valid library under this name
}

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC") or "cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler")

_LOAD = textwrap.dedent("""
    import importlib, json, os, sys
    from vsloco.formulations import native
    module, stem, folder = sys.argv[1:4]
    mod = importlib.import_module(module)
    out = {}
    for case in sys.argv[4:]:
        os.environ["VSLOCO_CACHE"] = os.path.join(folder, case)
        native._loaded.clear()
        loaded = mod.load() is not None
        out[case] = [loaded, native.library_problem(native.kernel_path(stem, mod.SOURCE, mod._CFLAGS))]
    print("RESULT " + json.dumps(out))
""")


def _kernel_source(module):
    mod = __import__(module, fromlist=["load"])
    stem = KERNELS[module]
    flags = mod._CFLAGS
    return stem, mod.SOURCE, flags


def _run(code, *argv, env=None):
    return subprocess.run([sys.executable, "-c", code, *map(str, argv)], capture_output=True, text=True,
                          timeout=300, env={**os.environ, **(env or {})})


def _damaged_copies(folder, good, other: bytes) -> None:
    """folder/<case>/<good's name>: the library damaged as DAMAGES says, beside good's record
    (a cache in which only the library's bytes went wrong)."""
    for case, damage in DAMAGES.items():
        so = folder / case / good.name
        so.parent.mkdir()
        so.write_bytes(damage(good.read_bytes(), other))
        shutil.copy(str(good) + native.RECORD_SUFFIX, str(so) + native.RECORD_SUFFIX)


@pytest.mark.parametrize("module", KERNELS)
def test_a_damaged_kernel_is_rebuilt_with_one_line(tmp_path, module):
    stem, source, flags = _kernel_source(module)
    good = native.compile_kernel(stem, source, flags, cache_dir=tmp_path / "good")
    names = list(KERNELS)
    other_module = names[(names.index(module) + 1) % len(names)]
    o_stem, o_source, o_flags = _kernel_source(other_module)
    other = native.compile_kernel(o_stem, o_source, o_flags, cache_dir=tmp_path / "other").read_bytes()
    _damaged_copies(tmp_path, good, other)
    proc = _run(_LOAD, module, stem, tmp_path, *DAMAGES)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])  # a SIGBUS is -7
    result = json.loads(proc.stdout.split("RESULT ", 1)[1])
    lines = proc.stdout.splitlines()
    for case in DAMAGES:
        loaded, problem = result[case]
        assert loaded and problem is None, (case, result[case], proc.stderr)
        said = [ln for ln in lines if f"{stem}" in ln and f"/{case}/" in ln and "rebuilding" in ln]
        assert len(said) == 1, (case, proc.stdout)
    assert "Traceback" not in proc.stderr


def test_a_kernel_rebuild_that_fails_falls_back_with_one_line(tmp_path):
    stem, source, flags = _kernel_source("vsloco.controller.stiffness_native")
    good = native.compile_kernel(stem, source, flags, cache_dir=tmp_path / "good")
    so = tmp_path / "bad" / good.name
    so.parent.mkdir()
    so.write_bytes(good.read_bytes()[:1000])
    proc = _run(_LOAD, "vsloco.controller.stiffness_native", stem, tmp_path, "bad", env={"CC": "false", "PATH": ""})
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.split("RESULT ", 1)[1])
    assert result["bad"][0] is False  # the Python path serves
    fallback = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(fallback) == 1 and stem in fallback[0] and "Python path" in fallback[0], proc.stderr


def test_a_library_without_its_record_or_with_other_bytes_is_refused(tmp_path):
    stem, source, flags = _kernel_source("vsloco.sim.contact_native")
    so = native.compile_kernel(stem, source, flags, cache_dir=tmp_path)
    assert native.library_problem(so) is None
    data = bytearray(so.read_bytes())
    data[-1] ^= 0xFF  # same size, still a complete ELF file: only the sha256 tells
    so.write_bytes(bytes(data))
    assert "sha256" in native.library_problem(so)
    os.unlink(str(so) + native.RECORD_SUFFIX)
    assert "record" in native.library_problem(so)
    assert native.library_problem(tmp_path / "none.so") == "missing"


_SOLVER = textwrap.dedent("""
    import sys, warnings
    import numpy as np
    from pathlib import Path
    from vsloco.formulations import codegen, force_qp
    warnings.simplefilter("ignore")
    for case in sys.argv[3:]:
        fun, kind = codegen.get_solver(force_qp, force_qp.Params(mu=float(sys.argv[2])),
                                       cache_dir=Path(sys.argv[1]) / case)
        out = fun(p_foot_com=np.zeros(12), mass=100.0, com_acc_des=np.zeros(3),
                  jc_act=np.zeros((12, 20)), contact_mask=np.ones(4))
        print("RESULT", case, kind, bool(np.all(np.isfinite(np.array(out["f_contact"])))))
""")


def test_a_damaged_generated_solver_is_rebuilt_in_a_subprocess(tmp_path):
    from vsloco.formulations import force_qp  # mu 0.47: a cache key no other test uses
    good = codegen.build_library(force_qp, force_qp.Params(mu=0.47), cache_dir=tmp_path / "good", log=lambda m: None)
    stem, source, flags = _kernel_source("vsloco.sim.contact_native")
    other = native.compile_kernel(stem, source, flags, cache_dir=tmp_path / "other").read_bytes()
    _damaged_copies(tmp_path, good, other)
    proc = _run(_SOLVER, tmp_path, 0.47, *DAMAGES)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    for case in DAMAGES:
        assert f"RESULT {case} generated True" in proc.stdout, proc.stdout
        said = [ln for ln in proc.stdout.splitlines() if f"/{case}/" in ln and "rebuilding" in ln]
        assert len(said) == 1, (case, proc.stdout)
        assert native.library_problem(tmp_path / case / good.name) is None
