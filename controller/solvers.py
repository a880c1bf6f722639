"""The controller's solvers: generated C where available, interpreted CasADi otherwise (said once).

Each solver is a callable taking the formulation's named inputs as keyword arguments and
returning a dict of numpy arrays by output name.
"""
from __future__ import annotations

import importlib
import warnings

import numpy as np


class NamedCall:
    """Call a casadi Function by input name; outputs as numpy arrays by name."""

    def __init__(self, fun, kind: str) -> None:
        self.fun = fun
        self.kind = kind
        self.name = fun.name()

    def __call__(self, **inputs) -> dict[str, np.ndarray] | None:
        """Outputs by name, or None when the solver raised (ill-posed data, solver error):
        the caller falls back and counts it; nothing from a failed call reaches the joints."""
        try:
            out = self.fun.call({k: np.asarray(v, dtype=float) for k, v in inputs.items()})
        except RuntimeError:
            return None
        return {k: np.asarray(v.full()) for k, v in out.items()}


def solved(out: dict | None, *names: str) -> bool:
    """The call returned, reported success, and the named outputs are finite."""
    if out is None or "success" in out and not float(np.ravel(out["success"])[0]) > 0.5:
        return False
    return all(np.all(np.isfinite(out[n])) for n in names)


def load_solver(name: str, params=None, generated: bool = True) -> NamedCall:
    module = importlib.import_module(f"vsloco.formulations.{name}")
    params = params if params is not None else module.Params()
    if generated:
        try:
            codegen = importlib.import_module("vsloco.formulations.codegen")
            fun, kind = codegen.get_solver(module, params)
            return NamedCall(fun, kind)
        except ImportError:
            pass
    warnings.warn(f"{name}: using the interpreted CasADi Function (no generated library)", stacklevel=2)
    return NamedCall(module.build(params), "interpreted")


def load_solvers(params_by_name: dict, generated: bool = True) -> dict[str, NamedCall]:
    return {name: load_solver(name, p, generated) for name, p in params_by_name.items()}
