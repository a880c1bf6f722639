"""`vsloco study contact-stiffness` with a stand-in runner (in the sweep's worker processes)."""
from __future__ import annotations

import json

from vsloco.sim.config import RunConfig
from vsloco.studies.experiments import contact_stiffness_study as study
from vsloco.studies.config_io import load_config


def fake_run(cfg, out_dir, progress=True):
    """A stand-in whose landings get harder with a stiffer contact; variable falls at 1e6 N/m;
    no landing_force_median_N (as summaries before that field existed)."""
    k = cfg.sim.contact.stiffness
    ok = not (cfg.mode == "variable" and k >= 1e6)
    return {"success": ok, "fell": not ok, "peak_landing_force_N": 400.0 + k / 1e3 + (50.0 if cfg.mode == "high" else 0.0),
            "joint_tracking_rms_rad": 0.01, "solver_failures": 0}


def test_contact_stiffness_study_sweeps_both_modes_over_the_stiffnesses(tmp_path, monkeypatch):
    from vsloco.sim import runner
    monkeypatch.setattr(runner, "run", fake_run)
    lines = []
    out = study.run_contact_stiffness(RunConfig(duration=4.0), tmp_path, log=lines.append, progress=False)
    rows = out["rows"]
    assert list(rows) == ["high_k2e5", "high_k5e5", "high_k1e6", "variable_k2e5", "variable_k5e5", "variable_k1e6"]
    for label, row in rows.items():
        cfg = load_config(tmp_path / label / "config.toml")
        assert cfg.sim.contact.model == "compliant" and cfg.terrain == "steps" and cfg.scenario == "walk"
        assert (cfg.mode, cfg.sim.contact.stiffness) == (row["mode"], row["contact_stiffness_N_m"])
        assert cfg.duration == 4.0
    assert rows["high_k5e5"]["peak_landing_force_N"] == 950.0 and rows["high_k5e5"]["status"] == "ok"
    assert rows["variable_k1e6"]["success"] is False and rows["variable_k1e6"]["landing_force_median_N"] is None
    md = (tmp_path / "contact_stiffness.md").read_text()
    assert "| variable_k1e6 | variable | 1e+06 | ok | no | yes | 1400 | - |" in md
    data = json.loads((tmp_path / "contact_stiffness.json").read_text())
    assert data["stiffnesses_N_m"] == [2e5, 5e5, 1e6] and data["runs"]["high_k2e5"]["peak_landing_force_N"] == 650.0
    assert [p.name for p in out["files"]] == ["contact_stiffness.md", "contact_stiffness.json", "results.csv",
                                              "contact_stiffness.png"]
    assert (tmp_path / "contact_stiffness.png").stat().st_size > 1000


def test_contact_stiffness_study_refuses_its_swept_keys(capsys):
    from vsloco.studies import cli
    assert cli.main(["study", "contact-stiffness", "--set", "sim.contact.stiffness=3e5"]) == 2
    assert "sim.contact.stiffness" in capsys.readouterr().err
