"""The shared interval estimates (`vsloco.studies.statistics`) against values worked by hand
(Wilson's formula at z = 1.96, to 4 decimals) and the bootstrap's own invariants."""
import numpy as np
import pytest

from vsloco.studies import statistics


def test_wilson_and_bootstrap_intervals():
    assert statistics.wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    low, high = statistics.wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-4)
    assert statistics.wilson_interval(0, 0) == (None, None)
    groups = [[100.0, 110.0], [300.0], [200.0, 210.0, 190.0]]
    est, lo, hi = statistics.bootstrap_interval(groups, np.median)
    assert est == 195.0 and lo <= est <= hi and lo >= 100.0 and hi <= 300.0 and hi > lo
    assert statistics.bootstrap_interval(groups, np.median) == (est, lo, hi)  # seeded
    assert statistics.bootstrap_interval([[5.0], [5.0]], np.median) == (5.0, 5.0, 5.0)
    assert statistics.bootstrap_interval([[], []], np.median) == (None, None, None)
