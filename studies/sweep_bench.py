"""`vsloco bench --sweep`: throughput of the sweep engines (runs per hour) on one small batch.

The batch: SWEEP_RUNS short flat walks in variable mode (SWEEP_DURATION_S of simulated time,
torque noise 1 Nm with a seed per run, so the runs differ), swept into a fresh folder by each
engine in turn: local with 1 job, local with 2 jobs, and a local Ray instance with 2 CPUs (when
Ray is installed; its start-up is counted, it is part of a sweep). The wall time covers the
whole sweep (worker start, solver loading from the cache, the runs, writing the folders).
A benchmark, not a test: nothing checks these numbers.
"""
from __future__ import annotations

import dataclasses
import json
import tempfile
import time
from pathlib import Path

SWEEP_RUNS = 6
SWEEP_DURATION_S = 4.0


def batch(n: int = SWEEP_RUNS, duration: float = SWEEP_DURATION_S):
    from vsloco.sim.config import RunConfig
    from vsloco.studies.sweep import SweepRun
    base = RunConfig(terrain="flat", duration=duration)
    return [SweepRun(f"flat{k}", dataclasses.replace(
        base, seed=k, sim=dataclasses.replace(base.sim, torque_noise_std=1.0))) for k in range(n)]


def bench_sweeps(json_path: Path | None = None, n_instances: int | None = None) -> int:
    """Sweep the batch with each engine, print runs per hour; `n_instances` is the batch size."""
    from vsloco.studies.sweep import SweepOptions, run_sweep
    runs = batch(n_instances or SWEEP_RUNS)
    engines = [("local", 1), ("local", 2)]
    try:
        import ray  # noqa: F401
        engines.append(("ray", 2))
    except ImportError:
        print("ray is not installed: the Ray engine is left out (pip install \"vsloco[cluster]\")")
    results = []
    print(f"{len(runs)} flat walks of {runs[0].config.duration:g} s each, per engine:")
    print(f"{'engine':8s} {'jobs':>4s} {'wall s':>8s} {'runs/h':>8s} {'ok':>4s}")
    for engine, jobs in engines:
        with tempfile.TemporaryDirectory(prefix="vsloco-sweep-bench-") as tmp:
            t0 = time.perf_counter()
            result = run_sweep(runs, Path(tmp), SweepOptions(engine=engine, jobs=jobs, progress=False),
                               log=lambda s: None)
            wall = time.perf_counter() - t0
        ok = sum(row["status"] == "ok" for row in result.rows.values())
        results.append({"engine": engine, "jobs": jobs, "runs": len(runs), "ok": ok, "wall_s": wall,
                        "runs_per_hour": 3600.0 * len(runs) / wall})
        print(f"{engine:8s} {jobs:4d} {wall:8.1f} {3600.0 * len(runs) / wall:8.0f} {ok:4d}")
    if json_path is not None:
        Path(json_path).write_text(json.dumps({"batch_runs": len(runs), "duration_s": runs[0].config.duration,
                                               "results": results}, indent=2) + "\n", encoding="utf-8")
    return 0 if all(r["ok"] == r["runs"] for r in results) else 1
