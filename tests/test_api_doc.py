"""The Python API (`vsloco.studies.api`): docs/api.md's example runs as written, and the
wrappers return what the run and the study folders hold."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from vsloco.studies import api

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def doc_example() -> str:
    """The one ```python block of docs/api.md."""
    blocks = re.findall(r"^```python\n(.*?)^```", DOC.read_text(encoding="utf-8"), re.S | re.M)
    assert len(blocks) == 1, f"{DOC}: {len(blocks)} python blocks, expected the one example"
    return blocks[0]


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """The example, run in a fresh folder: its namespace and that folder."""
    pytest.importorskip("pandas")
    folder = tmp_path_factory.mktemp("api_doc")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(folder)
        namespace: dict = {}
        exec(compile(doc_example(), str(DOC), "exec"), namespace)
    return namespace, folder


def test_the_docs_example_runs(example):
    ns, folder = example
    stand, walk, log, table = ns["stand"], ns["walk"], ns["log"], ns["table"]
    # what the example printed comes from the folders it left
    assert stand.summary == json.loads((folder / "runs/api-stand/summary.json").read_text())
    assert stand.summary["fell"] is False and stand.config.sim.torque_noise_std == 0.5
    assert walk.summary["scenario"] == "walk" and walk.config.mode == "high"
    np.testing.assert_array_equal(log["f_true.rb.z"].to_numpy(), walk.log["f_true"][:, 11])
    assert len(log) == len(walk.log["t"]) and log["t"].iloc[-1] == pytest.approx(2.0, abs=0.01)
    assert len(table) == 4 and set(table["status"]) == {"ok"}
    assert sorted(table["label"]) == sorted(p.name for p in (folder / "runs/api-step-height").iterdir()
                                            if (p / "summary.json").is_file())


def test_a_run_folder_opens_again(example):
    ns, folder = example
    again = api.Run.open(folder / "runs/api-walk")
    assert again.config == ns["walk"].config and again.summary == ns["walk"].summary
    assert list(again.frame().columns) == list(ns["log"].columns)


def test_sweep_resumes_and_refuses_flags_it_does_not_take(example):
    ns, folder = example
    logs = []
    table = api.sweep("step-height", folder / "runs/api-step-height", quick=True, jobs=1, figures=False,
                      log=logs.append)
    assert list(table["label"]) == list(ns["table"]["label"])
    assert table["reused"].all() and not ns["table"]["reused"].any()  # nothing ran again
    assert any("already complete" in line for line in logs), logs
    with pytest.raises(ValueError, match="medium"):
        api.sweep("step-height", folder / "x", modes=["medium"])
    with pytest.raises(ValueError, match="takes no n"):
        api.sweep("tank", folder / "x", n=3)
    with pytest.raises(ValueError, match="unknown"):
        api.sweep("no-such-study", folder / "x")


def test_bad_input_is_a_one_line_value_error(tmp_path):
    with pytest.raises(ValueError, match="sim.friction") as exc:
        api.load_config(**{"sim.friction": -1.0})
    assert "\n" not in str(exc.value)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "other.txt").write_text("x")
    with pytest.raises(ValueError, match="not an empty folder"):
        api.run(api.load_config(scenario="stand", duration=0.01), tmp_path / "busy")
    assert api.load_config(sim={"friction": 0.6}).sim.friction == 0.6
    assert "step-height" in api.studies()
