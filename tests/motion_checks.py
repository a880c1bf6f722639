"""Checks shared by the motion-formulation tests (jerk MPC, IK cascade)."""
import numpy as np

from vsloco.formulations import codegen, qp_build


def rel_diff(a, b) -> float:
    """max|a - b| / max(1, max|b|), as `vsloco verify` reports it."""
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    return float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b))))


def outputs(fun, inst, flat: bool = False) -> dict:
    return {k: (np.array(v).ravel() if flat else np.array(v)) for k, v in fun.call(inst).items()}


def solve_cases(fun, make_instance, n: int, seed: int, flat: bool = False) -> list:
    """[(instance, outputs)] for n seeded instances; make_instance(rng, i) -> instance."""
    rng = np.random.default_rng(seed)
    cases = []
    for i in range(n):
        inst = make_instance(rng, i)
        cases.append((inst, outputs(fun, inst, flat)))
    return cases


def assert_generated_matches_interpreted(fun, cases, tmp_path, flat: bool = False) -> None:
    """Generate C with DAQP, compile, load, and compare every output on the given cases."""
    c_path = codegen.generate(fun, tmp_path)
    gen = codegen.load(codegen.compile_shared(c_path, "daqp"), fun.name())
    assert gen.name_in() == fun.name_in() and gen.name_out() == fun.name_out()
    for inst, out in cases:
        g = outputs(gen, inst, flat)
        for key in out:
            np.testing.assert_allclose(g[key], out[key], atol=1e-12, rtol=1e-10, err_msg=key)


def assert_explicit_data_matches_ad(decl, values: dict) -> None:
    """The declaration's explicit QP data equal those differentiated from its f and g."""
    vals = {k: values[k] for k in decl.p_names()}
    e = qp_build.qp_data_function(decl, "explicit").call(vals)
    d = qp_build.qp_data_function(decl, "ad", from_ad=True).call(vals)
    for key in e:
        np.testing.assert_allclose(np.array(e[key]), np.array(d[key]), atol=1e-10, rtol=1e-12,
                                   err_msg=key)
