"""Short stand, flat and steps runs in each mode agree with the stored reference runs: every
discrete channel, the touchdowns' times, legs and kinds and the summary's counts equal; every
continuous channel, foothold and summary value within the tolerance `reference_runs.py` states
for it (round-off on another CPU, BLAS build, compiler or numpy version, or with the C kernels
off, stays far inside it; a parameter changed by 1% does not). `reference_runs.py` says how to
regenerate them."""
import dataclasses

import pytest

from reference_runs import RUNS, UPDATE_HINT, compare, config, load, reduce, run

STORED, RECORDED = load()


@pytest.mark.parametrize("name", sorted(RUNS))
def test_short_run_agrees_with_the_reference(name, tmp_path):
    compare(reduce(run(name, tmp_path)), STORED[name], RECORDED)


def test_a_one_percent_change_is_caught_and_said(tmp_path):
    # the estimator's cutoff +1%: it moves f_est alone, by 4.5e-4 of its scale (45 times f_est's
    # tolerance); the contact flags, the plan and the motion stay as they were
    cfg = config("stand_flat_high")
    estimator = cfg.controller.estimator
    cfg = dataclasses.replace(cfg, controller=dataclasses.replace(
        cfg.controller, estimator=dataclasses.replace(estimator, cutoff_hz=1.01 * estimator.cutoff_hz)))
    with pytest.raises(AssertionError) as exc:
        compare(reduce(run("stand_flat_high", tmp_path, cfg)), STORED["stand_flat_high"], RECORDED)
    lines = str(exc.value).splitlines()
    assert lines[1].strip().startswith("f_est: max |diff| = ") and lines[-1].strip().startswith(UPDATE_HINT)
    assert len(lines) == 3, lines  # f_est alone
