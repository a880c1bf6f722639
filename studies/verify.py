"""`vsloco generate` and `vsloco verify` bodies.

``generate_all`` code-generates, compiles and loads every registered formulation (three
printed steps per formulation, with paths). ``verify_all`` compares each formulation's solver
(the generated library when one is cached or can be built, else the interpreted Function,
which is then said) with an independent cvxpy + clarabel model written from the paper on
seeded random feasible instances (and, for a formulation that softens its constraints, instances
only the softened form solves), reports the maximum relative differences of the solution
and the objective, the solver's own KKT residuals (computed inside the Function from the QP
data and the solver's multipliers), Ipopt as a third opinion where a model exists (MPC, IK),
and returns 1 on any mismatch.

Relative difference of an output: max|a - b| / max(1, max|b|), per named output; the
solution difference is the largest over the reference's solution outputs, the objective
difference is that of ``cost``.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np

from vsloco.formulations import codegen, registry
from vsloco.formulations.runtime import FastCall

SOLUTION_TOL = 1e-5
OBJECTIVE_TOL = 1e-5
KKT_TOL = 1e-6
KKT_PREFIXES = ("stationarity", "primal_infeasibility", "complementarity")
INFEASIBLE_SHARE = 4
"""One instance that only a softened formulation solves (``random_infeasible_instance``, the
jerk MPC's) per this many random feasible ones."""


def generate_all(cache_dir=None, formulations=None, solver: str = "daqp", force: bool = False,
                 log=print) -> int:
    """Generate, build and load every formulation; 0 on success, 1 with one line on error."""
    for name in formulations or registry.names():
        module = registry.get(name)
        params = module.Params()
        try:
            so = codegen.build_library(module, params, solver=solver, cache_dir=cache_dir,
                                       log=log, force=force)
            codegen.load(so, module.NAME)
        except (codegen.CodegenError, codegen.LibraryError, OSError) as exc:  # OSError: the cache is no folder
            print(f"vsloco generate: {' '.join(str(exc).split())}", file=sys.stderr)
            return 1
        log(f"[{name}] load: {so}")
    return 0


def rel_diff(a, b) -> float:
    a = np.asarray(a, float).ravel()
    b = np.asarray(b, float).ravel()
    if a.shape != b.shape:
        return float("inf")
    return float(np.max(np.abs(a - b), initial=0.0) / max(1.0, np.max(np.abs(b), initial=0.0)))


def _flat_like(out: np.ndarray, ref) -> np.ndarray:
    """The FastCall output in the reference's element order (references use row-major)."""
    ref = np.asarray(ref, float)
    if ref.ndim == 2 and out.ndim == 2 and out.shape == ref.shape:
        return out
    if ref.ndim == 2 and out.ndim == 1 and out.size == ref.size:
        return out.reshape(ref.shape, order="F")
    return out


@dataclass
class Row:
    name: str
    kind: str = "-"
    instances: int = 0
    solution: float = 0.0
    objective: float = 0.0
    kkt: float = 0.0
    ipopt: float | None = None
    ipopt_instances: int = 0
    failures: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def passed(self) -> bool:
        return (not self.failures and self.solution <= SOLUTION_TOL
                and self.objective <= OBJECTIVE_TOL and self.kkt <= KKT_TOL
                and (self.ipopt is None or self.ipopt <= SOLUTION_TOL))


def compare(outputs: dict, ref: dict) -> tuple[float, float]:
    """(solution rel diff, objective rel diff) of FastCall outputs against a reference dict."""
    sol = 0.0
    for key, val in ref.items():
        if key == "cost" or key not in outputs:
            continue
        sol = max(sol, rel_diff(_flat_like(outputs[key], val), val))
    obj = rel_diff(outputs["cost"], ref["cost"]) if "cost" in ref else 0.0
    return sol, obj


def kkt_of(outputs: dict) -> float:
    vals = [float(np.max(np.abs(v))) for k, v in outputs.items() if k.startswith(KKT_PREFIXES)]
    return max(vals, default=0.0)


def verify_formulation(name: str, n_instances: int = 200, seed: int = 0, cache_dir=None,
                       ipopt_instances: int = 20, extra_instances=None, build: bool = True,
                       log=print, params=None) -> Row:
    from vsloco.studies import reference_models as refs

    module = registry.get(name)
    params = module.Params() if params is None else params
    row = Row(name)
    t0 = time.perf_counter()
    fun, row.kind = codegen.get_solver(module, params, cache_dir, build=build, log=lambda *_: None)
    call = FastCall(fun, row.kind)
    reference = refs.reference_solver(name, params)
    ipopt = refs.third_opinion(name, params)
    rng = np.random.default_rng(seed)
    instances = [module.random_instance(rng, params) for _ in range(n_instances)]
    # a formulation with softened constraints also gives instances only the softened form solves
    infeasible = getattr(module, "random_infeasible_instance", None)
    if infeasible is not None:
        instances += [infeasible(rng, params) for _ in range(max(1, n_instances // INFEASIBLE_SHARE))]
    instances += list(extra_instances or [])
    for inst in instances:  # FormulationError (exit 2) on an instance the Function cannot take
        module.check_instance(params, inst)
    for k, inst in enumerate(instances):
        call(**inst)
        if not call.success:
            row.failures.append(f"instance {k}: solver status {call.status}, success flag off")
        out = {o: call.get(o) for o in call.output_names}
        row.kkt = max(row.kkt, kkt_of(out))
        try:
            ref = reference(inst)
        except Exception as exc:  # noqa: BLE001 - any reference failure is a reported mismatch
            row.failures.append(f"instance {k}: reference failed: {exc}")
            continue
        sol, obj = compare(out, ref)
        row.solution, row.objective = max(row.solution, sol), max(row.objective, obj)
        if ipopt is not None and k < ipopt_instances:
            try:
                third = ipopt(inst)
            except Exception as exc:  # noqa: BLE001
                row.failures.append(f"instance {k}: ipopt failed: {exc}")
                continue
            s3, o3 = compare(out, third)
            row.ipopt = max(row.ipopt or 0.0, s3, o3)
            row.ipopt_instances += 1
    row.instances = len(instances)
    row.seconds = time.perf_counter() - t0
    return row


def format_table(rows: list[Row]) -> str:
    head = (f"{'formulation':<14}{'solver':<13}{'instances':>10}{'max rel diff x':>16}"
            f"{'max rel diff J':>16}{'max KKT res':>13}{'ipopt rel diff':>16}{'time s':>8}  result")
    lines = [head, "-" * len(head)]
    for r in rows:
        ip = f"{r.ipopt:.2e} ({r.ipopt_instances})" if r.ipopt is not None else "-"
        lines.append(f"{r.name:<14}{r.kind:<13}{r.instances:>10}{r.solution:>16.2e}"
                     f"{r.objective:>16.2e}{r.kkt:>13.2e}{ip:>16}{r.seconds:>8.1f}  "
                     f"{'pass' if r.passed else 'FAIL'}")
    return "\n".join(lines)


def verify_all(n_instances: int = 200, seed: int = 0, cache_dir=None, formulations=None,
               ipopt_instances: int = 20, extra_instances: dict | None = None,
               build: bool = True, log=print, params: dict | None = None) -> int:
    """Verify every formulation; prints the table; 0 when all pass, 1 on any mismatch.

    ``extra_instances`` maps formulation name -> list of recorded input dicts (for example
    from simulation run logs) verified in addition to the random ones; ``params`` maps a
    formulation name to the Params those instances were recorded with (default Params else).
    """
    if not isinstance(n_instances, (int, np.integer)) or n_instances < 1:
        raise ValueError(f"instances: must be a positive integer, got {n_instances!r}")
    rows = []
    for name in formulations or registry.names():
        rows.append(verify_formulation(name, n_instances, seed, cache_dir, ipopt_instances,
                                       (extra_instances or {}).get(name), build, log,
                                       (params or {}).get(name)))
    log(format_table(rows))
    log(f"tolerances: solution {SOLUTION_TOL:g}, objective {OBJECTIVE_TOL:g}, KKT {KKT_TOL:g} "
        f"(rel diff = max|a-b| / max(1, max|b|) per output)")
    for r in rows:
        for msg in r.failures[:5]:
            log(f"{r.name}: {msg}")
        if len(r.failures) > 5:
            log(f"{r.name}: ... {len(r.failures) - 5} more failures")
    return 0 if all(r.passed for r in rows) else 1
