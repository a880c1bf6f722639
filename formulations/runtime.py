"""Low-overhead calls of a casadi Function from Python (``Function.buffer``).

``FastCall`` preallocates one numpy array per input and output and binds them to a casadi
FunctionBuffer, so a call only copies the changed inputs in and evaluates. Measured on these
machines a buffer call of an Eq. 18-shaped QP costs about half of a plain keyword call.

    solver = fast_solver("stiffness_qp", params)       # generated C when available
    solver.set("kp_prev", kp); ...                      # or solver(kp_prev=kp, ...)
    solver.evaluate()
    kp_dot = solver.out("kp_dot"); ok = solver.success
"""
from __future__ import annotations

import casadi as ca
import numpy as np


class InputError(ValueError):
    """Wrong input name or size for a FastCall (maps to exit status 2 in the CLI)."""


class FastCall:
    """Named, preallocated buffers around ``fun.buffer()``.

    Inputs and outputs are stored flat in casadi's column-major order; ``set`` accepts any
    array of the right size (matrices are flattened column-major), ``out`` returns a view
    reshaped to the output's shape (valid until the next evaluation) and ``get`` a copy.
    ``status`` is the generated function's return flag (0 = ok); ``success`` also requires a
    ``success`` output (when the Function has one) to be 1.
    """

    def __init__(self, fun: ca.Function, kind: str = "interpreted"):
        self.fun = fun
        self.kind = kind
        self._buf, self._eval = fun.buffer()
        self._in: dict[str, np.ndarray] = {}
        self._in_shape: dict[str, tuple[int, int]] = {}
        self._in_view: dict[str, np.ndarray] = {}
        for i, name in enumerate(fun.name_in()):
            if fun.nnz_in(i) != fun.numel_in(i):
                raise InputError(f"{fun.name()}: input {name!r} is sparse; FastCall needs dense inputs")
            arr = np.zeros(fun.nnz_in(i))
            self._buf.set_arg(i, memoryview(arr))
            self._in[name] = arr
            self._in_shape[name] = (fun.size1_in(i), fun.size2_in(i))
            # A matrix input is written through its column-major view: one copy, no temporary.
            self._in_view[name] = arr.reshape(self._in_shape[name], order="F")
        self._out: dict[str, np.ndarray] = {}
        self._out_sp: dict[str, ca.Sparsity] = {}
        for i, name in enumerate(fun.name_out()):
            arr = np.zeros(fun.nnz_out(i))
            self._buf.set_res(i, memoryview(arr))
            self._out[name] = arr
            self._out_sp[name] = fun.sparsity_out(i)
        self.status = 0

    @property
    def input_names(self) -> list[str]:
        return list(self._in)

    @property
    def output_names(self) -> list[str]:
        return list(self._out)

    def set(self, name: str, value) -> None:
        try:
            dst = self._in[name]
        except KeyError:
            raise InputError(f"{self.fun.name()}: unknown input {name!r}") from None
        v = np.asarray(value, dtype=float)
        if v.size != dst.size:
            raise InputError(f"{self.fun.name()}: input {name!r} has {v.size} entries, "
                             f"expected {self._in_shape[name]}")
        if v.ndim > 1 and v.shape == self._in_shape[name]:
            self._in_view[name][...] = v
        else:
            dst[:] = v.ravel(order="F") if v.ndim > 1 else v.ravel()

    def evaluate(self) -> int:
        self._eval()
        self.status = int(self._buf.ret())
        return self.status

    def __call__(self, **inputs) -> "FastCall":
        for k, v in inputs.items():
            self.set(k, v)
        self.evaluate()
        return self

    def out(self, name: str) -> np.ndarray:
        """The output as a (view when dense) array of its shape; column vectors are 1-D."""
        sp = self._out_sp[name]
        raw = self._out[name]
        if sp.nnz() != sp.numel():
            return np.array(ca.DM(sp, raw).full())
        if sp.size2() == 1:
            return raw
        return raw.reshape(sp.size1(), sp.size2(), order="F")

    def get(self, name: str) -> np.ndarray:
        return np.array(self.out(name), copy=True)

    def outputs(self) -> dict[str, np.ndarray]:
        return {k: self.get(k) for k in self._out}

    @property
    def success(self) -> bool:
        if self.status != 0:
            return False
        if "success" in self._out:
            return bool(self._out["success"][0] > 0.5)
        return True


def fast_solver(name: str, params=None, cache_dir=None, *, solver: str = "daqp",
                solver_options: dict | None = None, build: bool = True, log=print) -> FastCall:
    """FastCall on ``codegen.get_solver(name, ...)``; ``.kind`` tells generated/interpreted."""
    from .codegen import get_solver
    fun, kind = get_solver(name, params, cache_dir, solver=solver, solver_options=solver_options,
                           build=build, log=log)
    return FastCall(fun, kind)
