"""Short stand, flat and steps runs in each mode reproduce the stored reference digests bit for
bit (with the C physics kernel, as by default): every log channel, the schema, the touchdowns,
the recorded solver calls and the summary's deterministic fields (`log_digests.py` says what
is digested and how to regenerate them)."""
import json
from pathlib import Path

import pytest

from log_digests import RUNS, run_and_digest

REFERENCE = json.loads((Path(__file__).parent / "data" / "log_digests.json").read_text())


def _kernels_off() -> bool:
    from vsloco.sim import contact_native, physics_native
    return physics_native.load() is None or contact_native.load() is None


@pytest.mark.parametrize("name", sorted(RUNS))
def test_short_run_is_bit_identical_to_the_reference(name, tmp_path):
    if _kernels_off():  # the fallback's numbers differ from them by round-off (test_physics_native)
        pytest.skip("the reference digests are the C physics kernel's: it is off (VSLOCO_PHYSICS_NATIVE=0, "
                    "VSLOCO_CONTACT_NATIVE=0 or no C compiler)")
    digests = run_and_digest(name, tmp_path)
    expected = REFERENCE[name]
    assert sorted(digests) == sorted(expected)
    differing = [key for key in sorted(expected) if digests[key] != expected[key]]
    assert not differing, f"{name}: channels differ from the reference: {differing}"
