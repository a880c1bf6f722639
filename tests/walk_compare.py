"""Two short closed-loop walks compared channel by channel: a numerical change (a closed form,
a C kernel) keeps the discrete channels and stays within the solvers' tolerance elsewhere."""
import numpy as np

from vsloco.sim import runner
from vsloco.sim.config import RunConfig

DISCRETE = ("contact", "phase", "swing_leg", "solver_failures", "t", "kc_z_des", "kd")
"""Channels that must be equal: contact flags, planner phases, counters, time, set-points."""


def walk_log(tmp_path, name: str, duration: float) -> dict:
    """The log channels of a variable-mode walk up the steps of `duration` s, run into tmp_path/name."""
    runner.run(RunConfig(scenario="walk", terrain="steps", duration=duration, mode="variable"), tmp_path / name,
               progress=False)
    with np.load(tmp_path / name / "log.npz") as data:
        return {k: data[k] for k in data.files if k not in ("meta", "schema")}


def assert_walks_agree(new: dict, old: dict, rel: float = 1e-6) -> None:
    """Same channels and shapes; DISCRETE equal; the rest within `rel` of each channel's scale.
    The two logs must differ somewhere (both paths ran)."""
    assert sorted(new) == sorted(old)
    assert not all(np.array_equal(new[k], old[k]) for k in new)  # the two paths did run
    for name in sorted(new):
        a, b = new[name], old[name]
        assert a.shape == b.shape, name
        if name in DISCRETE:
            np.testing.assert_array_equal(a, b, err_msg=name)
        else:  # DAQP's tolerances are 1e-6 and finer; the walks differ by round-off, grown
            scale = max(float(np.nanmax(np.abs(b))), 1.0)
            np.testing.assert_allclose(a, b, rtol=0.0, atol=rel * scale, err_msg=name)
