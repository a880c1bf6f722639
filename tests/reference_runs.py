"""Eight short reference runs, stored channel by channel, and their comparison with a fresh run.

A 1 s stand in modes high and low, a 3 s walk on flat ground and a 3 s walk up the steps in modes
high, low and variable (`RUNS`) are kept in `tests/data/reference_runs.npz`: the discrete channels
(`walk_compare.DISCRETE`) at every control tick, the continuous ones every `KEEP_EVERY`-th tick
in float32, the touchdown list and the summary's fields that do not depend on the wall clock.
`tests/test_reference_runs.py` runs them again and compares them with
`walk_compare.assert_walks_agree` (discrete channels equal, the rest within `TOLERANCES`).

    python tests/reference_runs.py            # compare the current code with the stored runs and
                                              # print each channel's difference (exit 1 if one fails)
    python tests/reference_runs.py --update   # re-run the eight and rewrite the stored file: do
                                              # this, and commit the file, after an intended change
                                              # of the controller's or the simulation's numbers

The stored file records the versions it was made with (numpy, casadi, pinocchio, dartpy); a
comparison made with other versions says so, as a hint when it fails.
"""
from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))  # walk_compare, when run as a script
from walk_compare import DISCRETE, assert_walks_agree, scale  # noqa: E402

REFERENCE = Path(__file__).parent / "data" / "reference_runs.npz"

RUNS = {f"{scenario}_{terrain}_{mode}": (scenario, terrain, duration, mode)
        for scenario, terrain, duration, modes in (("stand", "flat", 1.0, ("high", "low")),
                                                   ("walk", "flat", 3.0, ("high", "low", "variable")),
                                                   ("walk", "steps", 3.0, ("high", "low", "variable")))
        for mode in modes}
"""name -> (scenario, terrain, duration [s], mode): a short stand, flat and steps walk per mode. The
stand in mode variable is the stand in mode high (`RunConfig.mode`: standing uses the high gains,
it has no stiffness QP; its log was the high stand's bit for bit), so it is not run."""

KEEP_EVERY = 10
"""Continuous channels are stored every 10th control tick (20 Hz at the 200 Hz control rate), in
float32, which keeps the file near 360 kB; the discrete ones are stored at every tick. A change of
the controller moves the whole closed-loop trajectory, not single ticks."""

# Tolerances, as fractions of each channel's scale (walk_compare.scale: its largest magnitude, at
# least 1 in its unit). Measured (December 2026, x86-64 AMD EPYC, numpy 2.4.6, casadi 3.8.2, pin
# 4.1.0, dartpy 6.20.0, gcc 12): the largest difference over the eight runs from the same runs with
#  - the C physics, contact and stiffness kernels off (the Python paths: round-off apart),
#  - OpenBLAS's kernels for another CPU (OPENBLAS_CORETYPE=Prescott, =Sandybridge),
#  - every generated solver and kernel built with -march=haswell -ffp-contract=fast (fused
#    multiply-adds, as another compiler's defaults could give),
#  - the kernels off, Prescott and numpy's SIMD dispatch off (NPY_DISABLE_CPU_FEATURES=X86_V3) at once,
# was at most 4.2e-9 of the scale (f_true), at most 2.6e-10 for every channel outside FORCES;
# numpy's SIMD dispatch off alone, OPENBLAS_NUM_THREADS=1 and numpy 2.0.0 (the oldest pyproject
# allows) left every channel bit for bit.
# Each tolerance is 1000 times the largest difference measured on its channels, rounded up to a
# power of ten and no finer than 1e-6 (the float32 storage rounds to 6e-8 of the scale). A genuine
# change moves the channels far more: pitch stiffness kp_high +1% moves the steps walks' base_pos by
# 1.1e-3, com_des by 1.2e-4, f_true by 0.33 of their scales; the CoM MPC's jerk weight alpha +1%
# moves com_des by 7.6e-4, tau by 0.38; the estimator's cutoff +1% moves f_est by 3.4e-3. Each
# fails every run that uses the changed value (test_reference_runs checks one of them).
FORCES = ("f_des", "f_est", "f_true", "fz_true_mean", "fz_true_peak", "qd", "tau", "tau_ff", "storage_v")
"""Forces, torques and velocities: the contact's stiffness makes them the most sensitive to
round-off (measured up to 4.2e-9 of their scale)."""
TOLERANCES = {**dict.fromkeys(("base_pos", "base_quat", "base_rpy", "com_pos", "com_des", "feet_pos",
                               "feet_des", "q", "q_des", "qd_des", "kp", "kp_pitch", "kp_dot", "kc_z",
                               "e_tank", "tau_limit_slack"), 1e-6),
              **dict.fromkeys(FORCES, 1e-5)}
"""channel -> tolerance, as a fraction of its scale (the measurements above); a channel not listed
gets assert_walks_agree's default, 1e-6."""

SUMMARY_REL = 1e-5
"""Summary values (distance, peak forces, energies, ...) agree within 1e-5 of max(|value|, 1):
they are taken from the channels (measured up to 1.1e-9); their counts and flags are equal."""

WALL_CLOCK = ("realtime_factor", "control_tick_median_ms")
"""Summary fields measured on the wall clock: not part of the run's result."""

UPDATE_HINT = "if the change is intended, regenerate the reference: python tests/reference_runs.py --update"


def config(name: str):
    """The RunConfig of run `name`."""
    from vsloco.sim.config import RunConfig
    scenario, terrain, duration, mode = RUNS[name]
    return RunConfig(scenario=scenario, terrain=terrain, duration=duration, mode=mode)


def run(name: str, out_root: Path, cfg=None) -> dict:
    """Run `name` (or `cfg` in its place) into out_root/name: its log channels, "summary" (dict)
    and "touchdowns" (list)."""
    from vsloco.sim import runner
    folder = out_root / name
    runner.run(cfg or config(name), folder, progress=False)
    with np.load(folder / "log.npz", allow_pickle=False) as data:
        out = {k: data[k] for k in data.files if k not in ("meta", "schema")}
        out["touchdowns"] = json.loads(str(data["meta"]))["touchdowns"]
    summary = json.loads((folder / "summary.json").read_text())
    out["summary"] = {k: v for k, v in summary.items() if k not in WALL_CLOCK}
    return out


def reduce(log: dict) -> dict:
    """What is kept of a run: discrete channels whole, continuous ones every KEEP_EVERY-th tick."""
    return {k: v if k in ("summary", "touchdowns") or k in DISCRETE else v[::KEEP_EVERY]
            for k, v in log.items()}


def versions() -> dict:
    import casadi
    import dartpy
    import pinocchio
    return {"numpy": np.__version__, "casadi": casadi.__version__, "pinocchio": pinocchio.__version__,
            "dartpy": dartpy.__version__}


def save(runs: dict, path: Path = REFERENCE) -> None:
    """Store reduced runs (name -> `reduce(run(...))`) in one compressed npz."""
    arrays = {"versions": np.array(json.dumps(versions()))}
    for name, log in runs.items():
        for k, v in log.items():
            if k in ("summary", "touchdowns"):
                v = np.array(json.dumps(v))
            elif k not in DISCRETE:  # float32: 6e-8 of the channel's scale, far below TOLERANCES
                v = v.astype(np.float32)
            arrays[f"{name}/{k}"] = v
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


def load(path: Path = REFERENCE) -> tuple[dict, dict]:
    """(name -> stored run, the versions it was recorded with)."""
    runs: dict = {name: {} for name in RUNS}
    with np.load(path, allow_pickle=False) as data:
        recorded = json.loads(str(data["versions"]))
        for key in data.files:
            if key == "versions":
                continue
            name, channel = key.split("/", 1)
            value = data[key]
            runs[name][channel] = (json.loads(str(value)) if channel in ("summary", "touchdowns")
                                   else value.astype(float))
    return runs, recorded


ADDED_SUMMARY_FIELDS = {"robot": "centauro"}
"""Summary fields added after the stored runs were recorded, with the value they must have."""


def _summary_failures(new: dict, old: dict) -> list[str]:
    failures = [f"summary {key}: {new.get(key)!r}, expected {value!r}"
                for key, value in ADDED_SUMMARY_FIELDS.items() if key not in old and new.get(key) != value]
    if failures:
        return failures
    new = {k: v for k, v in new.items() if k in old or k not in ADDED_SUMMARY_FIELDS}
    if sorted(new) != sorted(old):
        return [f"summary fields differ: {sorted(set(new) ^ set(old))}"]
    failures = []
    for key in sorted(old):
        a, b = new[key], old[key]
        if isinstance(b, float) or (isinstance(b, list) and any(isinstance(x, float) for x in b)):
            x, y = (np.array(v if isinstance(v, list) else [v], dtype=float) for v in (a, b))
            if x.shape != y.shape or not np.array_equal(np.isnan(x), np.isnan(y)):
                failures.append(f"summary {key}: {a}, expected {b}")
            elif np.nanmax(np.abs(x - y) / np.maximum(np.abs(y), 1.0), initial=0.0) > SUMMARY_REL:
                failures.append(f"summary {key}: {a}, expected {b} (allowed {SUMMARY_REL:.0e} of max(|value|, 1))")
        elif a != b:
            failures.append(f"summary {key}: {a!r}, expected {b!r}")
    return failures


def _touchdown_failures(new: list, old: list) -> list[str]:
    """Touchdowns: the same times, legs and kinds; footholds within feet_pos's tolerance."""
    events = [[(e["t"], e["leg"], e["kind"]) for e in x] for x in (new, old)]
    if events[0] != events[1]:
        return [f"touchdowns (t, leg, kind): {events[0]}, expected {events[1]}"]
    moved = max((float(np.max(np.abs(np.subtract(a["pos"], b["pos"])))) for a, b in zip(new, old)), default=0.0)
    allowed = TOLERANCES["feet_pos"]  # m, over the 1 m floor of walk_compare.scale
    return [f"touchdown footholds: moved {moved:.3g} m, allowed {allowed:.0e}"] if moved > allowed else []


def compare(fresh: dict, stored: dict, recorded: dict | None = None) -> None:
    """AssertionError naming every channel, touchdown or summary field of `fresh` (a `reduce`d run)
    out of tolerance of `stored`, by how much, and how to regenerate the reference."""
    hint = UPDATE_HINT
    if recorded and recorded != versions():
        hint += f" (the reference was recorded with {recorded}, this is {versions()})"
    extra = [*_touchdown_failures(fresh["touchdowns"], stored["touchdowns"]),
             *_summary_failures(fresh["summary"], stored["summary"])]
    channels, expected = ({k: v for k, v in x.items() if k not in ("summary", "touchdowns")}
                          for x in (fresh, stored))
    assert_walks_agree(channels, expected, tolerances=TOLERANCES, must_differ=False,
                       hint="\n  ".join([*extra, hint]))
    assert not extra, "\n  ".join(["out of tolerance:", *extra, hint])


def contact_margin_N(log: dict) -> float:
    """How close the estimated vertical forces come to the contact threshold f_up (N). The contact
    flags (and the touchdowns and phases they drive) are compared exactly: that holds wherever f_est
    stays within its tolerance and no force comes closer to the threshold than that tolerance. In
    the stored runs the margin is 0.0057 N (0.196 N before the lift guard and the tangential
    regularization), f_est's tolerance 0.0097 to 0.011 N and the largest difference
    measured 4e-6 N; `--update` warns when a new reference comes closer."""
    from vsloco.controller.params import EstimatorParams
    return float(np.min(np.abs(log["f_est"][:, 2::3] - EstimatorParams().f_up)))


def _report(runs: dict, stored: dict) -> int:
    from walk_compare import channel_difference
    failed = 0
    for name, log in runs.items():
        try:
            compare(log, stored[name])
            status = "agrees"
        except AssertionError as exc:
            failed, status = failed + 1, f"FAILS\n  {exc}"
        worst = sorted(((channel_difference(log[k], stored[name][k]), k) for k in log
                        if k not in DISCRETE and k not in ("summary", "touchdowns")), reverse=True)[:3]
        print(f"{name}: {status}; largest differences over scale: "
              + ", ".join(f"{k} {d:.1e} (allowed {TOLERANCES.get(k, 0):.0e})" for d, k in worst))
    return 1 if failed else 0


def main(argv: list[str]) -> int:
    if argv not in ([], ["--update"]):
        print("usage: python tests/reference_runs.py [--update]", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        logs = {name: run(name, Path(tmp)) for name in RUNS}
    if not argv:
        return _report({name: reduce(log) for name, log in logs.items()}, load()[0])
    for name, log in logs.items():
        margin, allowed = contact_margin_N(log), TOLERANCES["f_est"] * scale(log["f_est"])
        if margin < allowed:
            print(f"warning: {name}: an estimated vertical force comes within {margin:.3g} N of the contact "
                  f"threshold, inside f_est's tolerance ({allowed:.3g} N): round-off elsewhere may flip a contact")
    save({name: reduce(log) for name, log in logs.items()})
    print(f"wrote {REFERENCE} ({REFERENCE.stat().st_size // 1024} kB, {versions()})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
