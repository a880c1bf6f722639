"""Shared problem factories for the QP formulation tests (force_qp, stiffness_qp, codegen,
verify): parameters, seeded feasible instances, solved cases, one generated library per
formulation per test session, and the KKT / reference checks every formulation gets."""
from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
from pathlib import Path

import numpy as np

from vsloco.formulations import codegen, qp_build, registry
from vsloco.formulations.runtime import FastCall

N_CASES = 20  # instances per property check: enough to hit 3- and 4-contact stances


def params(name: str):
    return registry.get(name).Params()


def instances(name: str, n: int = N_CASES, seed: int = 0, p=None) -> list[dict]:
    module = registry.get(name)
    p = p if p is not None else module.Params()
    rng = np.random.default_rng(seed)
    return [module.random_instance(rng, p) for _ in range(n)]


@functools.lru_cache(maxsize=None)
def interpreted(name: str):
    module = registry.get(name)
    return module.build(module.Params())


def solve(fun, inst: dict) -> dict[str, np.ndarray]:
    """Outputs by name as flat numpy arrays (column-major, as casadi stores them)."""
    return {k: np.array(v).ravel(order="F") for k, v in fun.call(inst).items()}


@functools.lru_cache(maxsize=None)
def session_cache() -> Path:
    """One temporary cache directory per test session (generated libraries live here),
    removed when the session's process exits."""
    path = Path(tempfile.mkdtemp(prefix="vsloco-test-cache-"))
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


@functools.lru_cache(maxsize=None)
def generated(name: str) -> FastCall:
    """The formulation's generated library, compiled at most once per test session."""
    module = registry.get(name)
    so = codegen.build_library(module, module.Params(), cache_dir=session_cache(),
                               log=lambda *_: None)
    return FastCall(codegen.load(so, module.NAME), "generated")


def kkt_from_data(name: str, inst: dict, out: dict) -> tuple[float, float, float]:
    """KKT residuals recomputed in numpy from the declaration's QP data and the multipliers
    (independent of the residuals the Function computes in-graph)."""
    module = registry.get(name)
    decl = module.declare(module.Params())
    data = qp_build.qp_data_function(decl, name + "_kkt")(**inst)
    h, c, a = (np.array(data[k]) for k in ("h", "c", "a"))
    lba, uba, lbx, ubx = (np.array(data[k]).ravel() for k in ("lba", "uba", "lbx", "ubx"))
    x = np.concatenate([out[k] for k in _parts(name)])
    lam_x, lam_g = out["lam_x"], out["lam_g"]
    stat = np.max(np.abs(h @ x + c.ravel() + a.T @ lam_g + lam_x))
    ax = a @ x
    primal = max(np.max(np.maximum(lba - ax, 0)), np.max(np.maximum(ax - uba, 0)),
                 np.max(np.maximum(lbx - x, 0)), np.max(np.maximum(x - ubx, 0)))

    def comp(v, lam, lo, hi):
        # natural residual: each multiplier is ~0 or its bound is ~active
        up = np.minimum(np.maximum(lam, 0.0), np.minimum(np.abs(hi - v), 1e20))
        dn = np.minimum(np.maximum(-lam, 0.0), np.minimum(np.abs(v - lo), 1e20))
        return float(np.max(np.maximum(up, dn)))

    return float(stat), float(primal), max(comp(ax, lam_g, lba, uba), comp(x, lam_x, lbx, ubx))


def _parts(name: str) -> tuple[str, ...]:
    return {"force_qp": ("f_contact",),
            "stiffness_qp": ("f_contact", "kp_dot", "tau_limit_slack")}[name]


def short_walk(tmp_path_factory, name: str, **config):
    """A short headless closed-loop walk (`RunConfig(scenario="walk", **config)`) into a fresh
    folder: (summary, loaded log, folder). DART and the solvers are imported here, not above."""
    from vsloco.sim import runner
    from vsloco.sim.config import RunConfig
    from vsloco.sim.runlog import load_log
    out = tmp_path_factory.mktemp(name)
    summary = runner.run(RunConfig(scenario="walk", **config), out, progress=False)
    return summary, load_log(out / "log.npz"), out
