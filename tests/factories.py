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
    x = np.concatenate([out[k] for k in _parts(name)])
    return kkt_of_qp_data(data, x, out["lam_x"], out["lam_g"])


def kkt_of_qp_data(data, x: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray) -> tuple[float, float, float]:
    """(stationarity, primal, complementarity) residuals of x and its multipliers on the QP data
    (h, c, a, lba, uba, lbx, ubx) of `qp_build.qp_data_function`."""
    h, c, a = (np.array(data[k]) for k in ("h", "c", "a"))
    lba, uba, lbx, ubx = (np.array(data[k]).ravel() for k in ("lba", "uba", "lbx", "ubx"))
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


# -- the stiffness QP's stress set ---------------------------------------------------------------
STRESS_RECORDED = Path(__file__).parent / "data" / "stiffness_qp_recorded.npz"
"""Stiffness-QP inputs recorded in closed loop (the population study under compliant contact,
variable mode): calls the generated solver failed (`recorded_failure` 1; large tracking errors
near falls) and a few it solved, with the Params they were solved with."""


def stress_params():
    """The stiffness QP's Params of the recorded runs (mu = 0.5 from the walk's friction)."""
    import dataclasses
    import json
    from vsloco.formulations import stiffness_qp
    with np.load(STRESS_RECORDED, allow_pickle=False) as data:
        raw = json.loads(str(data["params"]))
    kinds = {f.name: type(f.default) for f in dataclasses.fields(stiffness_qp.Params)}
    return stiffness_qp.Params(**{k: tuple(v) if kinds.get(k) is tuple else v for k, v in raw.items()})


def stress_instances(n_variants: int = 12, seed: int = 14) -> list[tuple[str, dict]]:
    """(kind, instance) of the stiffness QP's stress set: every recorded instance as it was,
    then `n_variants` seeded variants of each of 4 recorded and 4 random instances, each
    variant a draw of: stance target 3e4, 7e4 or 1e5 N/m (swing legs 1e4); tracking errors as
    recorded or 0.2 to 0.6 rad on every pitch joint (which drives the torques past their
    limits); tanks empty or full; previous stiffness as recorded, at kp_min, or at twice the
    high gains."""
    from vsloco.formulations import stiffness_qp
    p = stress_params()
    with np.load(STRESS_RECORDED, allow_pickle=False) as data:
        keys = [k for k in data.files if k not in ("params", "recorded_failure")]
        rec = [{k: np.array(data[k][i], float) for k in keys} for i in range(len(data["mass"]))]
        failed = data["recorded_failure"] > 0.5
    out = [("recorded failure" if f else "recorded", inst) for f, inst in zip(failed, rec)]
    rng = np.random.default_rng(seed)
    bases = [rec[i] for i in rng.choice(len(rec), 4, replace=False)]
    bases += [stiffness_qp.random_instance(rng, p) for _ in range(4)]
    high = np.tile([4000.0, 4000.0, 2000.0], p.n_feet)
    for base in bases:
        for _ in range(n_variants):
            v = {k: np.array(x, float) for k, x in base.items()}
            stance = np.asarray(v["contact_mask"], float).ravel() > 0.5
            v["kc_des"] = np.where(stance, rng.choice([3e4, 7e4, 1e5]), 1e4).reshape(v["kc_des"].shape)
            if rng.random() < 0.5:
                q = np.asarray(v["q_err"], float)
                v["q_err"] = np.where(q < 0, -1.0, 1.0) * rng.uniform(0.2, 0.6, q.shape)
            v["e_tank"] = np.full_like(v["e_tank"], rng.choice([0.0, p.e_max]))
            kp = rng.integers(3)
            if kp == 1:
                v["kp_prev"] = np.full_like(v["kp_prev"], p.kp_min)
            elif kp == 2:
                v["kp_prev"] = high.reshape(v["kp_prev"].shape)
            out.append(("generated", v))
    return out
