"""Signals end the whole tree (sim/processes.py): a signal to a sweep's parent stops its workers
and exits 128 + signum with one line; a double Ctrl-C while the figures and the GIF draw exits
at once with the log kept; no child outlives its parent; a Ray address that does not answer is
refused at once, before any folder is made."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from vsloco.sim import processes
from vsloco.sim.processes import Interrupted, Signals, descendants, exit_status
from vsloco.studies import cli
from vsloco.studies.sweep import SweepError, check_ray_address

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="the process tree is read from /proc, the parent-death signal is Linux's")
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "MPLBACKEND": "Agg"}
CLI = [sys.executable, "-m", "vsloco.studies.cli"]


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _wait_for(condition, timeout_s: float, proc: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        if proc is not None:
            assert proc.poll() is None, proc.communicate()[1][-2000:]
        time.sleep(0.05)


def _gone(pids, timeout_s: float = 10.0) -> list[int]:
    """The pids still running after up to `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while any(_running(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return [p for p in pids if _running(p)]


# -- the policy itself ---------------------------------------------------------------------------


def test_the_first_signal_raises_and_later_ones_wait_until_it_is_handled():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Interrupted) as info:
        with Signals():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)
    assert info.value.signum == signal.SIGTERM and exit_status(info.value) == 143
    with Signals():
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
        except Interrupted as exc:
            assert exit_status(exc) == 130
            os.kill(os.getpid(), signal.SIGTERM)  # during the clean-up: ignored
            time.sleep(0.2)
    assert signal.getsignal(signal.SIGTERM) is before  # restored


def test_a_deferred_signal_is_only_recorded():
    with Signals(defer=True) as signals:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.2)
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.2)
    assert signals.signum == signal.SIGTERM  # the first one


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork only")
@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 0), (signal.SIGTERM, 128 + signal.SIGTERM)])
def test_a_child_forked_inside_signals_is_not_handled_as_its_parent(signum, status):
    """A child forked while `Signals` is entered, signalled before it sets its own handlers (a
    signal to the group as `start_child` starts it): SIGINT is ignored there (no Interrupted, so
    no traceback from multiprocessing's bootstrap) and SIGTERM ends it with 128 + 15."""
    with Signals():
        pid = os.fork()
        if pid == 0:  # the child: the parent's handler is still installed
            code = 1
            try:
                os.kill(os.getpid(), signum)
                time.sleep(0.05)  # the handler runs here
                code = 0
            except BaseException:
                code = 3
            finally:
                os._exit(code)
        _, raw = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(raw) == status


def test_a_child_dies_with_its_parent(tmp_path):
    code = ("import multiprocessing as mp, signal, time\n"
            "from vsloco.sim.processes import start_child\n"
            "p = start_child(mp.get_context('fork'), time.sleep, (60,), death_signal=signal.SIGKILL)\n"
            "print(p.pid, flush=True); time.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, "-c", code], env=ENV, stdout=subprocess.PIPE, text=True)
    child = int(parent.stdout.readline())
    assert _running(child)
    parent.kill()
    parent.wait()
    assert _gone([child]) == []


# -- a real sweep --------------------------------------------------------------------------------


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL])
def test_a_signal_to_a_sweeps_parent_stops_its_workers(tmp_path, signum):
    """A real local sweep (the paper study, 2 jobs): SIGTERM to its parent stops both workers
    (each saves its partial log) and exits 143 with one line; after a SIGKILL the workers end
    too (they get SIGTERM from the kernel when their parent dies)."""
    pytest.importorskip("dartpy")
    out = tmp_path / "study"
    proc = subprocess.Popen(CLI + ["study", "paper", "--duration", "10", "--jobs", "2", "--no-figures",
                                   "--no-progress", "--out", str(out)],
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: len(descendants(proc.pid)) >= 2
                  and all((out / label / "worker.log").exists() for label in ("variable", "high")), 120, proc)
        workers = list(descendants(proc.pid))
        time.sleep(1.0)  # the runs are set up or running
        os.kill(proc.pid, signum)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert _gone(workers) == []
    if signum == signal.SIGTERM:
        assert proc.returncode == 143
        lines = err.strip().splitlines()
        assert lines == [f"interrupted: partial study in {out}"], err[-2000:]
    else:
        assert proc.returncode == -signal.SIGKILL
    for label in ("variable", "high"):  # each worker saved its partial log before it ended
        summary = json.loads((out / label / "summary.json").read_text())
        assert summary["interrupted"] is True and "SIGTERM" in summary["stop_reason"]
        assert "config_hash" not in summary  # not taken for a finished run by the next sweep


# -- figures and the GIF's process ---------------------------------------------------------------


@pytest.mark.parametrize("how", ["double ctrl-c", "sigterm", "sigkill"])
def test_a_signal_while_the_figures_draw_ends_the_gif_process_too(tmp_path, how):
    """`vsloco sim` of a short walk, stopped while it draws its figures and the GIF (in a child):
    two Ctrl-C 30 ms apart exit 130 at once, SIGTERM 143, each with one line and the log kept;
    after a SIGKILL of the parent the GIF's process ends too."""
    pytest.importorskip("dartpy")
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("the GIF is drawn in a process of its own only with a second CPU")
    out = tmp_path / "run"
    proc = subprocess.Popen(CLI + ["sim", "--duration", "2", "--no-progress", "--out", str(out)], env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _wait_for(lambda: (out / "summary.json").exists(), 180, proc)
        _wait_for(lambda: descendants(proc.pid), 30, proc)  # the GIF's process
        children = list(descendants(proc.pid))
        if how == "double ctrl-c":  # as a terminal sends them: to the whole group
            os.killpg(proc.pid, signal.SIGINT)
            time.sleep(0.03)
            os.killpg(proc.pid, signal.SIGINT)
        else:
            os.kill(proc.pid, signal.SIGTERM if how == "sigterm" else signal.SIGKILL)
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=30)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert _gone(children) == []
    assert (out / "log.npz").is_file()
    if how == "sigkill":
        assert proc.returncode == -signal.SIGKILL
        return
    assert proc.returncode == (130 if how == "double ctrl-c" else 143) and took < 10.0
    assert err.strip().splitlines() == [f"interrupted while drawing figures: log in {out}"], err[-2000:]


# -- a Ray address that does not answer ----------------------------------------------------------


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_ray_address_is_checked_before_ray_starts():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        check_ray_address(f"127.0.0.1:{s.getsockname()[1]}")  # something answers: Ray's to judge
        check_ray_address(f"ray://127.0.0.1:{s.getsockname()[1]}")
    port = _closed_port()
    with pytest.raises(SweepError, match=f"--address 127.0.0.1:{port}: cannot connect"):
        check_ray_address(f"127.0.0.1:{port}")
    with pytest.raises(SweepError, match="expected HOST:PORT"):
        check_ray_address("127.0.0.1")
    check_ray_address(None)
    check_ray_address("auto")


def test_a_study_on_a_ray_address_that_does_not_answer_fails_at_once_and_makes_no_folder(tmp_path, capsys):
    out = tmp_path / "study"
    t0 = time.monotonic()
    assert cli.main(["study", "paper", "--engine", "ray", "--address", f"127.0.0.1:{_closed_port()}",
                     "--out", str(out), "--no-progress"]) == 2
    assert time.monotonic() - t0 < 30.0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ("--address" in err[0] or "Ray is not installed" in err[0]), err
    assert not out.exists()


def test_a_half_started_library_tree_is_killed(tmp_path):
    sleeper = subprocess.Popen(["sleep", "60"])
    tree = {pid: started for pid, started in descendants().items() if pid == sleeper.pid}
    assert list(tree) == [sleeper.pid]
    processes.kill_left(tree)
    assert sleeper.wait(timeout=10) == -signal.SIGKILL
    processes.kill_left(tree)  # gone (or its pid reused): nothing is sent


def test_ctrl_c_as_a_run_ends_is_one_line_not_a_traceback(capsys, monkeypatch, tmp_path):
    """A KeyboardInterrupt after the run, outside the parts that say what they kept (here while
    the summary is formatted): one line, 130."""
    from test_cli import FakeRunner

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt
    module = type(sys)("vsloco.sim.runner")
    module.run = FakeRunner(None).run
    monkeypatch.setitem(sys.modules, "vsloco.sim.runner", module)
    monkeypatch.setattr(cli, "format_summary", interrupted)
    assert cli.main(["sim", "--out", str(tmp_path / "run"), "--no-figures"]) == 130
    assert capsys.readouterr().err.strip().splitlines() == ["vsloco: interrupted"]
    assert (tmp_path / "run" / "log.npz").is_file()
