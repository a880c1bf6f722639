"""Short stand, flat and steps runs in each mode reproduce the stored reference digests bit for
bit: every log channel, the schema, the touchdowns, the recorded solver calls and the summary's
deterministic fields (`log_digests.py` says what is digested and how to regenerate them)."""
import json
from pathlib import Path

import pytest

from log_digests import RUNS, run_and_digest

REFERENCE = json.loads((Path(__file__).parent / "data" / "log_digests.json").read_text())


@pytest.mark.parametrize("name", sorted(RUNS))
def test_short_run_is_bit_identical_to_the_reference(name, tmp_path):
    digests = run_and_digest(name, tmp_path)
    expected = REFERENCE[name]
    assert sorted(digests) == sorted(expected)
    differing = [key for key in sorted(expected) if digests[key] != expected[key]]
    assert not differing, f"{name}: channels differ from the reference: {differing}"
