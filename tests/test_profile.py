"""`vsloco profile`: the breakdown of a short run's loop time into its sections."""
import json

import pytest

from vsloco.sim.config import RunConfig
from vsloco.sim.profile import SECTIONS, format_profile, profile_run
from vsloco.studies.cli import main


def test_stand_breakdown_covers_the_loop_and_counts_the_calls():
    cfg = RunConfig(scenario="stand", duration=0.1, mode="high", terrain="flat")
    p = profile_run(cfg)
    steps = round(0.1 / cfg.sim.physics_dt)
    sections = p["sections"]
    assert list(sections) == [name for name, _ in SECTIONS]
    # one world step and one impedance per physics step, one controller tick per 200 Hz period
    assert sections["contact_model"]["calls"] == steps
    assert sections["joint_impedance"]["calls"] == 2 * steps  # the impedance and its joint read-out
    ticks = round(0.1 * cfg.sim.control_rate_hz)
    assert sections["tick_other"]["calls"] == ticks
    assert sections["logging"]["calls"] == ticks
    assert all(row["seconds"] >= 0 for row in sections.values())
    assert sum(row["seconds"] for row in sections.values()) == pytest.approx(p["loop_s"], rel=1e-9)
    assert p["sim_s"] == pytest.approx(0.1)
    table = format_profile(p)
    assert "contact_model" in table and "real-time factor" in table


def test_profile_cli_writes_json(tmp_path, capsys):
    out = tmp_path / "profile.json"
    assert main(["profile", "--scenario", "stand", "--terrain", "flat", "--duration", "0.05",
                 "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["scenario"] == "stand" and data["sections"]["physics"]["calls"] > 0
    assert "physics" in capsys.readouterr().out


def test_profile_cli_bad_json_folder_is_input_error(tmp_path, capsys):
    assert main(["profile", "--json", str(tmp_path / "nowhere" / "p.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--json" in err[0]


def test_closed_loop_bench_reports_speed_and_ticks(tmp_path, capsys):
    from vsloco.studies import bench
    out = tmp_path / "closed.json"
    assert bench.bench_closed_loop(json_path=out, modes=("high",), duration=0.2) == 0
    row = json.loads(out.read_text())["closed_loop"]["high"]
    assert row["ticks"] == 40 and row["sim_s"] == pytest.approx(0.2)
    assert row["realtime_factor"] == pytest.approx(row["sim_s"] / row["loop_s"])
    assert 0 < row["tick_median_ms"] <= row["tick_p99_ms"]
    assert "real-time" in capsys.readouterr().out


def test_bench_closed_loop_flag_delegates(monkeypatch, tmp_path):
    from vsloco.studies import bench
    calls = []
    monkeypatch.setattr(bench, "bench_closed_loop", lambda **kw: calls.append(kw) or 0)
    assert main(["bench", "--closed-loop", "--json", str(tmp_path / "b.json")]) == 0
    assert calls == [{"json_path": tmp_path / "b.json"}]


@pytest.mark.parametrize("argv, name", [(["--duration", "0"], "--duration"), (["--terrain", "nosuch"], "nosuch"),
                                        (["--mode", "stiff"], "--mode"), (["--set", "sim.nokey=1"], "nokey")])
def test_profile_bad_input_is_one_line_exit_2(argv, name, capsys):
    assert main(["profile", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name in err[0], err
