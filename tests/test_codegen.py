"""Code generation pipeline: generate, build, load, cache, fallbacks, one-line errors."""
import warnings

import numpy as np
import pytest

import factories as fx
from vsloco.formulations import codegen, force_qp
from vsloco.formulations.runtime import FastCall, InputError


@pytest.mark.parametrize("name", ["force_qp", "stiffness_qp"])
def test_generated_matches_interpreted(name):
    gen = fx.generated(name)
    fun = fx.interpreted(name)
    assert gen.fun.is_a("External")
    assert gen.fun.name_in() == fun.name_in() and gen.fun.name_out() == fun.name_out()
    for inst in fx.instances(name, seed=21):
        ref = fx.solve(fun, inst)
        gen(**inst)
        assert gen.status == 0 and gen.success
        for key, val in ref.items():
            np.testing.assert_allclose(gen.out(key).ravel(order="F"), val, rtol=1e-9,
                                       atol=1e-9, err_msg=key)


def test_three_visible_steps_then_cache(tmp_path):
    lines = []
    fun, kind = codegen.get_solver(force_qp, force_qp.Params(), tmp_path, log=lines.append)
    assert kind == "generated"
    steps = [ln.split(":")[0] for ln in lines]
    assert steps == ["[force_qp] generate", "[force_qp] build", "[force_qp] load"]
    so = codegen.library_path(force_qp, force_qp.Params(), cache_dir=tmp_path)
    assert so.is_file() and str(so) in lines[1] and str(so) in lines[2]
    lines.clear()
    _, kind = codegen.get_solver(force_qp, force_qp.Params(), tmp_path, log=lines.append)
    assert kind == "generated"
    assert [ln.split(":")[0] for ln in lines] == ["[force_qp] load"]  # no regeneration


def test_cache_key_depends_on_params_and_solver():
    base = codegen.cache_key(force_qp, force_qp.Params())
    assert base == codegen.cache_key(force_qp, force_qp.Params())
    assert base != codegen.cache_key(force_qp, force_qp.Params(mu=0.5))
    assert base != codegen.cache_key(force_qp, force_qp.Params(), solver="osqp")


def test_compile_error_is_one_line(tmp_path):
    bad = tmp_path / "broken.c"
    bad.write_text("int f( { return 0; }\n")
    with pytest.raises(codegen.CodegenError) as err:
        codegen.compile_shared(bad, "daqp")
    msg = str(err.value)
    assert "\n" not in msg and "broken.c" in msg and "failed" in msg


def test_missing_compiler_is_one_line(monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", "")
    with pytest.raises(codegen.CodegenError) as err:
        codegen.compiler()
    assert "\n" not in str(err.value) and "compiler" in str(err.value)


def test_fallbacks_warn_once(tmp_path, monkeypatch):
    monkeypatch.setattr(codegen, "_WARNED", set())
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        fun, kind = codegen.get_solver(force_qp, force_qp.Params(), tmp_path, build=False)
        codegen.get_solver(force_qp, force_qp.Params(), tmp_path, build=False)
    assert kind == "interpreted" and not fun.is_a("External")
    hits = [w for w in rec if issubclass(w.category, codegen.CodegenFallbackWarning)]
    assert len(hits) == 1 and "vsloco generate" in str(hits[0].message)


def test_solver_without_codegen_is_said(tmp_path, monkeypatch):
    monkeypatch.setattr(codegen, "_WARNED", set())
    with pytest.warns(codegen.CodegenFallbackWarning, match="cannot be code-generated"):
        _, kind = codegen.get_solver(force_qp, force_qp.Params(), tmp_path, solver="qpoases")
    assert kind == "interpreted"


def test_fastcall_rejects_bad_inputs():
    call = FastCall(fx.interpreted("force_qp"))
    with pytest.raises(InputError, match="unknown input 'nope'"):
        call.set("nope", 1.0)
    with pytest.raises(InputError, match="'mass' has 3 entries"):
        call.set("mass", np.zeros(3))
