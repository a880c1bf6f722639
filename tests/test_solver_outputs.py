"""A solve's outputs (`controller.solvers.Outputs`): membership without reading, and `solved`'s
finiteness check on the solver's own buffers, dense and sparse outputs alike."""
import casadi as ca
import numpy as np

from vsloco.controller.solvers import NamedCall, solved


def _call() -> NamedCall:
    a = ca.MX.sym("a", 3)
    sparse = ca.MX(ca.Sparsity.triplet(3, 3, [0, 2], [0, 1]), ca.vertcat(a[0], a[2]))
    fun = ca.Function("toy", [a], [ca.MX(1.0), 2 * a, sparse], ["a"], ["success", "x", "s"])
    return NamedCall(fun, "interpreted")


def test_membership_names_the_outputs_only():
    out = _call()(a=np.ones(3))
    assert "success" in out and "x" in out and "s" in out
    assert "y" not in out


def test_solved_sees_a_nan_in_a_dense_or_a_sparse_output():
    call = _call()
    out = call(a=np.array([1.0, 2.0, 3.0]))
    assert solved(out, "x", "s")
    assert solved(dict(out), "x", "s")
    out = call(a=np.array([1.0, np.nan, 3.0]))  # x has the NaN, s's nonzeros (a0, a2) do not
    assert not solved(out, "x") and solved(out, "s")
    assert not solved(dict(out), "x") and solved(dict(out), "s")
    out = call(a=np.array([1.0, 2.0, np.inf]))
    assert not solved(out, "s") and not solved(dict(out), "s")
