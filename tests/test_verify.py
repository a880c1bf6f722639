"""`vsloco verify` / `vsloco bench` harnesses on the QP formulations (few instances)."""
import json

import numpy as np
import pytest

import factories as fx
from vsloco.studies import bench, reference_models, verify

OWN = ["force_qp", "stiffness_qp"]


def test_rel_diff():
    assert verify.rel_diff([1.0, 2.0], [1.0, 2.0]) == 0.0
    assert verify.rel_diff([0.0, 1e-3], [0.0, 0.0]) == pytest.approx(1e-3)  # floor of 1
    assert verify.rel_diff([110.0], [100.0]) == pytest.approx(0.1)
    assert verify.rel_diff([1.0, 2.0], [1.0]) == float("inf")


def test_verify_passes_and_prints_the_table():
    lines = []
    rc = verify.verify_all(n_instances=8, formulations=OWN, cache_dir=fx.session_cache(),
                           log=lines.append)
    text = "\n".join(lines)
    assert rc == 0, text
    for name in OWN:
        row = next(ln for ln in text.splitlines() if ln.startswith(name))
        assert row.split()[1] == "generated" and row.split()[2] == "8" and row.endswith("pass")


def test_verify_fails_on_a_mismatch(monkeypatch):
    real = reference_models.reference_solver

    def perturbed(name, params):
        ref = real(name, params)

        def call(inst):
            out = dict(ref(inst))
            out["f_contact"] = out["f_contact"] + 1e-2
            return out
        return call

    monkeypatch.setattr(reference_models, "reference_solver", perturbed)
    lines = []
    rc = verify.verify_all(n_instances=3, formulations=["force_qp"], cache_dir=fx.session_cache(),
                           log=lines.append)
    assert rc == 1
    assert any(ln.startswith("force_qp") and ln.endswith("FAIL")
               for ln in "\n".join(lines).splitlines())


def test_verify_counts_recorded_instances():
    rec = fx.instances("force_qp", 2, seed=99)
    row = verify.verify_formulation("force_qp", 3, cache_dir=fx.session_cache(),
                                    extra_instances=rec)
    assert row.instances == 5 and row.passed


def test_bench_json_has_the_contract_keys(tmp_path):
    path = tmp_path / "bench.json"
    lines = []
    rc = bench.bench_all(json_path=path, n_instances=3, formulations=OWN,
                         cache_dir=fx.session_cache(), log=lines.append)
    assert rc == 0
    data = json.loads(path.read_text())
    assert set(data) == set(OWN)
    for row in data.values():
        for key in ("generated_median_us", "generated_p99_us", "interpreted_median_us",
                    "cvxpy_median_us", "instances"):
            assert key in row
        assert row["instances"] == 3 and all(np.isfinite(row[k]) for k in row if k.endswith("_us"))
    assert any(ln.startswith("stiffness_qp") for ln in "\n".join(lines).splitlines())


def test_bad_instance_count_is_a_value_error():
    with pytest.raises(ValueError, match="^instances:"):
        verify.verify_all(n_instances=0, formulations=OWN)
