"""One writer per folder (sim/folders.py): a run or a sweep holds its folder, a second writer is
refused naming the first, a dead owner's lock is taken over, temporary names are per process;
a study resumes only its own folder with the same options (studies/sweep.py::claim_study_folder)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from vsloco.sim.config import RunConfig
from vsloco.sim.folders import LOCK_NAME, FolderBusy, atomic_file, hold
from vsloco.studies import cli
from vsloco.studies.sweep import STUDY_NAME, StudyInputError, SweepOptions, claim_study_folder, run_sweep
from test_population_study import fake_run
from test_sweep import DRIVER, calls_of, counting_runner, runs

ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "MPLBACKEND": "Agg"}
SIM = [sys.executable, "-m", "vsloco.studies.cli", "sim", "--scenario", "stand", "--no-progress", "--no-figures"]


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _holder(folder: Path, command: str = "vsloco study paper") -> subprocess.Popen:
    """Another process holding `folder` until it is killed."""
    code = (f"import sys, time; from vsloco.sim.folders import hold\n"
            f"with hold({str(folder)!r}, {command!r}):\n    print('held', flush=True); time.sleep(120)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], env=ENV, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_holding_is_reentrant_in_one_process_and_releases_its_lock_file(tmp_path):
    folder = tmp_path / "f"
    with hold(folder, "vsloco test"):
        owner = json.loads((folder / LOCK_NAME).read_text())
        assert owner["pid"] == os.getpid() and owner["command"] == "vsloco test"
        with hold(folder, "again"):  # the CLI holds a run folder, the runner holds it again
            pass
        assert (folder / LOCK_NAME).exists()
    assert not (folder / LOCK_NAME).exists()


def test_a_second_process_is_refused_naming_the_owner(tmp_path):
    folder = tmp_path / "f"
    holder = _holder(folder)
    try:
        with pytest.raises(FolderBusy) as info:
            with hold(folder, "vsloco test"):
                pass
        line = str(info.value)
        assert f"pid {holder.pid}" in line and "vsloco study paper" in line and "\n" not in line
    finally:
        holder.kill()
        holder.wait()


def test_the_lock_of_a_dead_owner_is_taken_over_and_said(tmp_path):
    folder = tmp_path / "f"
    holder = _holder(folder)
    holder.kill()  # SIGKILL: no release, the lock file stays with its pid
    holder.wait()
    assert json.loads((folder / LOCK_NAME).read_text())["pid"] == holder.pid
    said = []
    with hold(folder, "vsloco test", say=said.append):
        assert json.loads((folder / LOCK_NAME).read_text())["pid"] == os.getpid()
    assert len(said) == 1 and f"pid {holder.pid}" in said[0] and "taking over" in said[0]


def test_a_lock_file_naming_a_dead_process_is_no_lock(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    (folder / LOCK_NAME).write_text(json.dumps({"pid": _dead_pid(), "host": "h", "command": "vsloco sim"}))
    said = []
    with hold(folder, "vsloco test", say=said.append):
        pass
    assert len(said) == 1 and "vsloco sim" in said[0]


def test_temporary_names_are_per_process(tmp_path, monkeypatch):
    seen = []
    real = os.replace

    def replace(src, dst):
        seen.append(Path(src).name)
        real(src, dst)
    monkeypatch.setattr(os, "replace", replace)
    from vsloco.sim.runlog import RunLog, write_summary
    write_summary(tmp_path / "summary.json", {"fell": False})
    RunLog({"t": ()}, 2).save(tmp_path / "log.npz")
    with atomic_file(tmp_path / "x.bin") as f:
        f.write(b"x")
    assert len(seen) == 3 and all(f".{os.getpid()}." in name for name in seen), seen
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.npz", "summary.json", "x.bin"]


def test_sim_into_a_held_folder_exits_2_naming_the_owner(tmp_path):
    out = tmp_path / "run"
    with hold(out, "vsloco sim"):
        proc = subprocess.run(SIM + ["--duration", "0.2", "--out", str(out)], env=ENV,
                              capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and f"pid {os.getpid()}" in lines[0] and str(out) in lines[0]
    assert list(out.iterdir()) == []  # nothing written by the refused run (the holder released its lock)


def test_two_sims_started_together_leave_one_run(tmp_path):
    """Two real `vsloco sim --out X` at once: exactly one runs; the other exits 2 with one line,
    naming the winner while it runs (or the folder as not empty if the winner already ended)."""
    pytest.importorskip("dartpy")
    out = tmp_path / "X"
    argv = SIM + ["--duration", "1.0", "--out", str(out)]
    procs = [subprocess.Popen(argv, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    done = [(p, *p.communicate(timeout=300)) for p in procs]
    codes = sorted(p.returncode for p, _, _ in done)
    assert codes == [0, 2], [(p.returncode, e) for p, _, e in done]
    winner = next(p for p, _, _ in done if p.returncode == 0)
    loser_err = next(e for p, _, e in done if p.returncode == 2).strip().splitlines()
    assert len(loser_err) == 1 and "Traceback" not in loser_err[0]
    assert f"pid {winner.pid}" in loser_err[0] or "not an empty folder" in loser_err[0], loser_err
    assert sorted(p.name for p in out.iterdir()) == ["config.toml", "log.npz", "summary.json"]
    assert json.loads((out / "summary.json").read_text())["interrupted"] is False


def test_a_second_sweep_on_a_folder_in_use_runs_nothing(tmp_path):
    script = tmp_path / "driver.py"
    script.write_text(textwrap.dedent(DRIVER))  # a sweep whose first run takes a minute
    out, calls = tmp_path / "s", tmp_path / "calls.txt"
    first = subprocess.Popen([sys.executable, str(script), str(out), str(calls), "r0"], env=ENV,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while calls_of(calls) != ["r0"] and time.monotonic() < deadline:
            assert first.poll() is None
            time.sleep(0.05)
        mine = tmp_path / "mine.txt"
        with pytest.raises(FolderBusy, match=f"pid {first.pid}"):
            run_sweep(runs(2), out, SweepOptions(jobs=2, progress=False), runner=counting_runner(mine),
                      log=lambda s: None)
        assert not mine.exists()  # the second sweep ran nothing
    finally:
        os.killpg(first.pid, 9)
        first.wait()


# -- a study resumes only its own folder ---------------------------------------------------------


def test_a_study_folder_is_resumed_only_by_the_same_study_and_options(tmp_path):
    out = tmp_path / "s"
    out.mkdir()
    base = RunConfig(duration=20.0)
    claim_study_folder(out, "paper", base, {})
    saved = (out / STUDY_NAME).read_text()
    claim_study_folder(out, "paper", RunConfig(duration=20.0), {})  # the same: resumed
    with pytest.raises(StudyInputError, match="holds a 'paper' study, not 'population'"):
        claim_study_folder(out, "population", base, {"quick": True})
    with pytest.raises(StudyInputError) as info:
        claim_study_folder(out, "paper", RunConfig(duration=2.0), {})
    assert "duration 20.0 there, 2.0 now" in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(StudyInputError, match="--n null there, 3 now"):
        claim_study_folder(out, "paper", base, {"n": 3})
    assert (out / STUDY_NAME).read_text() == saved  # nothing replaced


def test_a_folder_of_other_files_is_not_taken_for_a_study(tmp_path):
    out = tmp_path / "s"
    (out / "r0").mkdir(parents=True)
    (out / "r0" / "config.toml").write_text("")
    with pytest.raises(StudyInputError, match=f"holds no {STUDY_NAME}"):
        claim_study_folder(out, "paper", RunConfig(), {})
    assert not (out / STUDY_NAME).exists()


def test_the_cli_refuses_another_study_or_other_settings_and_replaces_nothing(tmp_path, monkeypatch, capsys):
    from vsloco.sim import runner
    monkeypatch.setattr(runner, "run", fake_run)
    out = tmp_path / "study"
    argv = ["study", "population", "--quick", "--out", str(out), "--no-progress", "--no-figures", "--jobs", "2"]
    assert cli.main(argv) == 0
    table = (out / "results.csv").read_bytes()
    calls = tmp_path / "calls.txt"
    calls.unlink()
    capsys.readouterr()
    for other, name in ((["--duration", "2"], "duration"), (["--seed", "5"], "seed")):
        assert cli.main(argv + other) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and name in err[0] and "other settings" in err[0], err
    assert cli.main(["study", "tank", "--quick", "--out", str(out), "--no-progress", "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds a 'population' study, not 'tank'" in err[0]
    assert not calls.exists() and (out / "results.csv").read_bytes() == table
    assert cli.main(argv) == 0 and not calls.exists()  # the same study and options: resumed, nothing rerun


def test_a_refused_study_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "new"
    assert cli.main(["study", "population", "--modes", "variable", "--reference", str(tmp_path / "none"),
                     "--quick", "--out", str(out), "--no-progress"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_file_system_without_locks_is_said_and_the_run_goes_on(tmp_path, monkeypatch):
    import errno
    import fcntl

    def no_locks(fd, how):
        raise OSError(errno.ENOLCK, "No locks available")
    monkeypatch.setattr(fcntl, "flock", no_locks)
    said = []
    with hold(tmp_path / "f", "vsloco test", say=said.append):
        pass
    assert len(said) == 1 and "cannot lock files" in said[0]
