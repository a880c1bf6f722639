"""`vsloco bench` body: solve times of generated C, interpreted CasADi and cvxpy + clarabel.

For each formulation the same seeded random instances are solved by
* the generated library (FastCall, i.e. casadi's Function.buffer),
* the interpreted casadi Function through the same FastCall path (so the ratio isolates code
  generation) and through a plain keyword call (the usual Python call, for reference),
* the cvxpy + clarabel reference model (parameterized problems re-solved, without the
  verification-only polishing stage; for models rebuilt per instance the time includes
  cvxpy's problem construction).
Times are wall-clock per solve (time.perf_counter) after a warm-up call (a warm-up pass over
all instances for the parameterized cvxpy models, which compile once per stance pattern). No timing claim
is checked anywhere in the test suite: this is a benchmark, not a test.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from vsloco.formulations import codegen, registry
from vsloco.formulations.runtime import FastCall


def _times(fn, instances, warm_all: bool = False) -> np.ndarray:
    # warm-up: first-call allocations; with warm_all every instance once (cvxpy compiles one
    # problem per stance pattern on first sight, which is setup, not solve time)
    for inst in instances if warm_all else instances[:1]:
        fn(inst)
    out = np.empty(len(instances))
    for k, inst in enumerate(instances):
        t0 = time.perf_counter()
        fn(inst)
        out[k] = time.perf_counter() - t0
    return out * 1e6


def _stats(us: np.ndarray) -> tuple[float, float]:
    return float(np.median(us)), float(np.percentile(us, 99))


def bench_formulation(name: str, n_instances: int = 100, seed: int = 1, cache_dir=None,
                      build: bool = True) -> dict:
    from vsloco.studies import reference_models as refs

    module = registry.get(name)
    params = module.Params()
    rng = np.random.default_rng(seed)
    instances = [module.random_instance(rng, params) for _ in range(n_instances)]
    fun, kind = codegen.get_solver(module, params, cache_dir, build=build, log=lambda *_: None)
    gen = FastCall(fun, kind)
    interp_fun = module.build(params)
    interp = FastCall(interp_fun, "interpreted")
    ref = refs.bench_reference(name, params)
    t_gen = _times(lambda i: gen(**i), instances)
    t_int = _times(lambda i: interp(**i), instances)
    t_kw = _times(lambda i: interp_fun(**i), instances)
    t_cvx = _times(ref, instances, warm_all=name in refs.PARAMETERIZED)
    row = {"instances": n_instances, "generated_kind": kind}
    for key, t in (("generated", t_gen), ("interpreted", t_int), ("interpreted_call", t_kw),
                   ("cvxpy", t_cvx)):
        row[f"{key}_median_us"], row[f"{key}_p99_us"] = _stats(t)
    row["cvxpy_over_generated"] = row["cvxpy_median_us"] / row["generated_median_us"]
    row["interpreted_over_generated"] = row["interpreted_median_us"] / row["generated_median_us"]
    return row


def format_table(rows: dict[str, dict]) -> str:
    def pair(r, key):
        return f"{r[key + '_median_us']:.0f}/{r[key + '_p99_us']:.0f}"

    head = (f"{'formulation':<14}{'n':>5}{'generated med/p99 us':>23}{'interp med/p99 us':>21}"
            f"{'interp call med us':>20}{'cvxpy med/p99 us':>20}{'cvxpy/gen':>11}{'interp/gen':>11}")
    lines = [head, "-" * len(head)]
    for name, r in rows.items():
        gen = pair(r, "generated") + ("" if r["generated_kind"] == "generated" else " (interp!)")
        lines.append(f"{name:<14}{r['instances']:>5}{gen:>23}{pair(r, 'interpreted'):>21}"
                     f"{r['interpreted_call_median_us']:>20.0f}{pair(r, 'cvxpy'):>20}"
                     f"{r['cvxpy_over_generated']:>10.1f}x{r['interpreted_over_generated']:>10.1f}x")
    return "\n".join(lines)


def terrain_boxes(n_boxes: int, x0: float = 0.6) -> tuple:
    """The ground and `n_boxes` 9 cm tiles, 2 cm high, on a 10 cm grid from x = `x0`, centred
    on y = 0 (100 x 100 tiles, 10 m x 10 m, for 10,000)."""
    from vsloco.sim.terrain import GROUND, Box
    side = int(np.ceil(np.sqrt(n_boxes)))
    return (GROUND, *(Box((x0 + 0.05 + 0.1 * (k % side), 0.1 * (k // side - (side - 1) / 2), 0.01),
                          (0.09, 0.09, 0.02)) for k in range(n_boxes)))


def bench_world(n_boxes: int = 10_000, contact_model: str = "compliant") -> dict:
    """Wall times on a terrain of `n_boxes` boxes under `contact_model`: building the simulated
    world (robot and, under rigid contact, the boxes near it), its first physics step, and a base
    moving along x from 0 to the far end at 10 Hz and 0.1 m/s (`World.update_terrain`, then one
    physics step per tick)."""
    from vsloco.sim.contact import ContactParams
    from vsloco.sim.terrain import Terrain
    from vsloco.sim.world import World
    terrain = Terrain("tiles", terrain_boxes(n_boxes))
    t0 = time.perf_counter()
    world = World(terrain, contact=ContactParams(model=contact_model))
    t1 = time.perf_counter()
    world.step(np.zeros(20))
    t2 = time.perf_counter()
    at_start = int(world.box_active.sum())
    end = max(b.position[0] for b in terrain.boxes)
    ticks, most = 0, at_start
    for x in np.arange(0.0, end + 0.01, 0.01):
        world.update_terrain(x, 0.0)
        world.step(np.zeros(20))
        ticks, most = ticks + 1, max(most, int(world.box_active.sum()))
    return {"contact": contact_model, "boxes": n_boxes, "build_s": t1 - t0, "first_step_s": t2 - t1, "boxes_at_start": at_start,
            "walk_ticks": ticks, "walk_tick_ms": 1e3 * (time.perf_counter() - t2) / ticks,
            "walk_most_active_boxes": most}


CLOSED_LOOP_MODES = ("high", "variable")
CLOSED_LOOP_SECONDS = 8.0
"""s. Simulated time of each closed-loop walk of the benchmark (the steps walk's first step-up
comes at about 30 s; the first 8 s hold the crawl's start and its first four swings)."""


def bench_closed_loop_mode(mode: str, duration: float = CLOSED_LOOP_SECONDS, terrain: str = "steps") -> dict:
    """One closed-loop walk as `vsloco sim` runs it (set-up not timed): its real-time factor and
    the control tick's median and p99 wall time."""
    from vsloco.sim import runner
    from vsloco.sim.config import RunConfig
    from vsloco.sim.resolve import resolve
    from vsloco.sim.terrain import get_terrain
    world_terrain = get_terrain(terrain)
    cfg = resolve(RunConfig(scenario="walk", mode=mode, terrain=terrain, duration=duration), terrain=world_terrain)
    setup = runner.build(cfg, world_terrain, {"scenario": "walk", "seed": cfg.seed, "terrain": terrain})
    cpu0 = time.process_time()
    from vsloco.sim.processes import Signals
    with Signals(defer=True) as signals:
        state = runner.loop(setup, signals, progress=False)
    cpu = time.process_time() - cpu0
    if state.error is not None:
        raise state.error
    sim_s = runner._sim_time(setup, state)
    ticks = np.asarray(state.tick_ms)
    return {"mode": mode, "terrain": terrain, "sim_s": sim_s, "loop_s": state.wall, "loop_cpu_s": cpu,
            "realtime_factor": sim_s / state.wall, "cpu_realtime_factor": sim_s / cpu,
            "tick_median_ms": float(np.median(ticks)), "tick_p99_ms": float(np.percentile(ticks, 99)),
            "ticks": int(ticks.size), "fell": state.fell}


def format_closed_loop(rows: dict[str, dict]) -> str:
    """The closed-loop table; CPU time is what the loop itself used, whatever else its core ran."""
    head = (f"{'closed loop':<18}{'sim s':>7}{'loop s':>8}{'real-time x':>13}{'tick med/p99 ms':>18}"
            f"{'loop CPU s':>12}{'sim s / CPU s':>15}")
    lines = [head, "-" * len(head)]
    for r in rows.values():
        name = f"{r['mode']} ({r['terrain']})"
        lines.append(f"{name:<18}{r['sim_s']:>7.1f}{r['loop_s']:>8.2f}{r['realtime_factor']:>12.2f}x"
                     f"{r['tick_median_ms']:>10.3f}/{r['tick_p99_ms']:<7.3f}{r['loop_cpu_s']:>12.2f}"
                     f"{r['cpu_realtime_factor']:>14.2f}x")
    return "\n".join(lines)


def bench_closed_loop(json_path=None, modes=CLOSED_LOOP_MODES, duration: float = CLOSED_LOOP_SECONDS,
                      log=print) -> int:
    """`vsloco bench --closed-loop`: the closed-loop table alone (JSON: {"closed_loop": rows})."""
    rows = {mode: bench_closed_loop_mode(mode, duration) for mode in modes}
    log(format_closed_loop(rows))
    if json_path is not None:
        Path(json_path).write_text(json.dumps({"closed_loop": rows}, indent=2) + "\n")
        log(f"wrote {json_path}")
    return 0


def bench_all(json_path=None, n_instances: int = 100, seed: int = 1, cache_dir=None,
              formulations=None, build: bool = True, log=print) -> int:
    """Print the benchmark table; with ``json_path`` also write it as JSON (one object per
    formulation with generated_median_us, generated_p99_us, interpreted_median_us,
    cvxpy_median_us, instances, and further keys; the whole benchmark adds "world" and
    "closed_loop": real-time factor and control tick median/p99 of an 8 s steps walk per mode,
    `bench_closed_loop_mode`). Returns 0."""
    if not isinstance(n_instances, (int, np.integer)) or n_instances < 2:
        raise ValueError(f"instances: must be an integer >= 2, got {n_instances!r}")
    rows = {name: bench_formulation(name, n_instances, seed, cache_dir, build)
            for name in (formulations or registry.names())}
    log(format_table(rows))
    log("times per solve in microseconds (median/p99); generated and interp use "
        "Function.buffer, 'interp call' the plain keyword call")
    if formulations is None:  # the whole benchmark: also the world's set-up on a large terrain
        rows["world"] = {}
        for model in ("compliant", "rigid"):
            world = rows["world"][model] = bench_world(contact_model=model)
            log(f"world with {world['boxes']} terrain boxes, {model} contact: built in "
                f"{world['build_s']:.2f} s ({world['boxes_at_start']} boxes colliding in DART at the "
                f"start), first physics step {1e3 * world['first_step_s']:.0f} ms; walking across: "
                f"{world['walk_tick_ms']:.2f} ms per update and step, at most "
                f"{world['walk_most_active_boxes']} boxes colliding in DART")
        rows["closed_loop"] = {mode: bench_closed_loop_mode(mode) for mode in CLOSED_LOOP_MODES}
        log(format_closed_loop(rows["closed_loop"]))
    if json_path is not None:
        Path(json_path).write_text(json.dumps(rows, indent=2) + "\n")
        log(f"wrote {json_path}")
    return 0
