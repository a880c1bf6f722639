"""Sweeps: a list of named run configurations in, one run folder each, one results table out.

    runs = [SweepRun("high", cfg_high), SweepRun("low", cfg_low)]
    result = run_sweep(runs, out_dir, SweepOptions(engine="local", jobs=2))
    result.summaries["high"]      # summary.json of out_dir/high/ (None when the run failed)
    out_dir / "results.csv"       # one row per run

Engines (`SweepOptions.engine`):
- `local`: each run in its own worker process (at most `jobs` at once), so a run that crashes
  or is killed takes only itself down. Worker processes are forked where the platform allows
  it, so they start with the parent's modules already imported.
- `ray`: each run is a Ray task (`ray.init(address=...)`, or a local instance with `jobs` CPUs
  when no address is given). The task runs in a scratch folder on its worker, which builds or
  loads the solvers from its own machine's cache, and sends the folder's files back; the run
  folders need no shared file system. Needs the `cluster` extra (`pip install "vsloco[cluster]"`).

Fault tolerance:
- A run whose folder holds a summary.json carrying the same `config_hash` is complete and is
  not run again: rerunning a killed sweep resumes where it stopped. The hash covers the whole
  resolved configuration and the contents of a terrain file it names.
- summary.json is written last, atomically (temporary file, then rename), with the hash: a
  run killed while writing leaves either no summary or one without that hash.
- A run that raises, or whose worker dies (kill -9, out of memory), is retried `retries` times
  (default once) and then recorded with status `error` and a one-line reason (in the table and
  in the run folder's error.json); the sweep goes on. A failed run is tried again by the next
  sweep over the same folder.

A local worker's standard output and error go to worker.log in its run folder.
Runs inside a sweep draw no per-run figures or GIF unless `SweepOptions.figures` (they can take
longer than a short run). One progress line (tqdm, on stderr) shows runs done, failed, running
and the estimated time left.
"""
from __future__ import annotations

import csv
import dataclasses
import faulthandler
import hashlib
import io
import json
import multiprocessing as mp
import os
import shutil
import socket
import sys
import tempfile
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

if TYPE_CHECKING:  # pandas is optional (vsloco[analysis]): `results_frame` imports it
    import pandas

from vsloco.sim.folders import hold, write_atomic  # noqa: F401 (write_atomic: part of this module's API)
from vsloco.sim.processes import Signals, start_child, stop

ENGINES = ("local", "ray")
RESULTS_NAME = "results.csv"
ERROR_NAME = "error.json"
HASH_KEY = "config_hash"
WALL_KEY = "sweep_wall_s"
REASON_MAX_CHARS = 300

RunFn = Callable[..., Mapping[str, Any]]
"""runner(cfg, out_dir, progress=False) -> summary, as `vsloco.sim.runner.run`."""
PostFn = Callable[[Path], Mapping[str, Any]]
"""post(run_dir) -> extra summary fields, computed on the worker after the run (and figures)."""


class SweepError(ValueError):
    """A sweep that cannot start (bad engine, Ray missing or unreachable); one-line message."""


class StudyInputError(ValueError):
    """A study's own input that does not fit (e.g. a `--reference` folder of other terrains);
    one-line message, exit status 2 at the CLI."""


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep."""

    label: str
    """Name of the run and of its folder under the sweep's folder."""
    config: Any
    """Its `RunConfig`."""
    files: Mapping[str, str] = field(default_factory=dict)
    """Text files written into the run folder before the run (name -> contents), e.g. the
    terrain file the configuration names; a configuration naming one of them by its path in
    the run folder gets the worker's copy."""
    tags: Mapping[str, Any] = field(default_factory=dict)
    """Extra columns of the run's row in the results table (e.g. the parameters a terrain file
    was generated from)."""


@dataclass(frozen=True)
class SweepOptions:
    """How a sweep runs (the `--engine`, `--jobs`, `--address`, `--figures` flags)."""

    engine: str = "local"
    """'local' (a process pool on this machine) or 'ray'. Default 'local'."""
    jobs: int | None = None
    """Runs at once on the local engine, CPUs of a local Ray instance. Default: this machine's
    cores."""
    address: str | None = None
    """Ray cluster address (`ray.init(address=...)`); None starts a local instance. Default None."""
    figures: bool = False
    """Draw each run's figures and GIF in its folder. Default False (studies draw their own)."""
    progress: bool = True
    """Show the progress line on stderr. Default True."""
    retries: int = 1
    """Further attempts of a run that raised or whose worker died. Default 1."""

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise SweepError(f"--engine: must be one of {', '.join(ENGINES)}, got {self.engine!r}")
        if self.jobs is not None and self.jobs < 1:
            raise SweepError(f"--jobs: must be at least 1, got {self.jobs}")
        if self.retries < 0:
            raise SweepError(f"retries: must be at least 0, got {self.retries}")


@dataclass
class SweepResult:
    """What a sweep returns: per label its row of the results table and its summary."""

    rows: dict[str, dict[str, Any]]
    summaries: dict[str, dict | None]
    table: Path
    out_dir: Path

    def run_dir(self, label: str) -> Path:
        return self.out_dir / label


def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


# --------------------------------------------------------------------------- hashing, completeness


def config_hash(cfg: Any) -> str:
    """sha256 of the resolved configuration (canonical JSON); a terrain file it names counts by
    its contents, not its path, so a run folder can be moved without a rerun."""
    from vsloco.studies.config_io import config_to_dict
    data = config_to_dict(cfg)
    terrain = data.get("terrain")
    if isinstance(terrain, str) and terrain.endswith(".toml") and Path(terrain).is_file():
        data["terrain"] = "file:" + hashlib.sha256(Path(terrain).read_bytes()).hexdigest()
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def complete_summary(run_dir: Path, digest: str) -> dict | None:
    """The run folder's summary when it is complete for configuration hash `digest`, else None."""
    from vsloco.sim.runlog import SUMMARY_NAME
    try:
        summary = json.loads((Path(run_dir) / SUMMARY_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return summary if isinstance(summary, dict) and summary.get(HASH_KEY) == digest else None


STUDY_NAME = "study.json"
"""A study's folder: the study's name, its options and its base configuration, written before
its first run; a later study resumes the folder only if they match."""


def _study_identity(study: str, base: Any, options: Mapping[str, Any]) -> dict:
    from vsloco.studies.config_io import config_to_dict
    opts = {k: (str(Path(v).resolve()) if isinstance(v, Path) else v) for k, v in options.items()
            if v is not None}
    return json.loads(json.dumps({"study": study, "options": opts, "config_hash": config_hash(base),
                                  "config": config_to_dict(base)}, sort_keys=True, default=str))


def _differences(saved: Mapping[str, Any], now: Mapping[str, Any]) -> list[str]:
    a: dict[str, Any] = {}
    b: dict[str, Any] = {}
    _flatten("", {**saved.get("config", {}), **{f"--{k}": v for k, v in saved.get("options", {}).items()}}, a)
    _flatten("", {**now.get("config", {}), **{f"--{k}": v for k, v in now.get("options", {}).items()}}, b)
    keys = sorted(k for k in a.keys() | b.keys() if a.get(k) != b.get(k))
    diffs = [f"{k} {json.dumps(a.get(k))} there, {json.dumps(b.get(k))} now" for k in keys]
    return diffs or ["the contents of the terrain file it names"]


def claim_study_folder(out_dir: Path, study: str, base: Any, options: Mapping[str, Any]) -> None:
    """Make `out_dir` the folder of `study` run from configuration `base` with `options` (the
    study's own flags: those that change its results), or check that it is: a folder holding
    this study with the same options is resumed (its complete runs are kept); one holding
    another study, the same study with other options, or other files is refused with
    StudyInputError (one line) and nothing in it is changed. An empty folder gets STUDY_NAME."""
    from vsloco.sim.folders import LOCK_NAME
    out_dir = Path(out_dir)
    now = _study_identity(study, base, options)
    path = out_dir / STUDY_NAME
    if not path.exists():
        if any(p.name != LOCK_NAME for p in out_dir.iterdir()):
            raise StudyInputError(f"--out: {out_dir} is not an empty folder and holds no {STUDY_NAME} "
                                  f"(another command's files, or a study from before vsloco saved its "
                                  f"options); choose a new folder")
        write_atomic(path, json.dumps(now, indent=2, sort_keys=True) + "\n")
        return
    try:
        saved = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise StudyInputError(f"--out: {path} cannot be read ({one_line(exc)}); choose a new folder") from None
    if not isinstance(saved, dict) or saved.get("study") != study:
        other = saved.get("study") if isinstance(saved, dict) else None
        raise StudyInputError(f"--out: {out_dir} holds a {other!r} study, not {study!r}; choose a new folder")
    if saved.get("config_hash") != now["config_hash"] or saved.get("options") != now["options"]:
        diffs = _differences(saved, now)
        more = f" and {len(diffs) - 3} more" if len(diffs) > 3 else ""
        raise StudyInputError(f"--out: {out_dir} holds a {study!r} study made with other settings "
                              f"({'; '.join(diffs[:3])}{more}); resume it with the same settings or "
                              f"choose a new folder")


def one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    line = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return line[:REASON_MAX_CHARS]


# --------------------------------------------------------------------------- one run (worker side)


@dataclass(frozen=True)
class _Task:
    label: str
    config: Any
    run_dir: str
    files: Mapping[str, str]
    figures: bool
    runner: RunFn | None
    post: PostFn | None


def _default_runner() -> RunFn:
    import importlib
    return importlib.import_module("vsloco.sim.runner").run  # looked up per call: tests swap it


def execute(task: _Task) -> dict:
    """Run one task into task.run_dir: its files, config.toml, the run, figures when asked, the
    post hook. Returns {"summary", "wall_s", "extra"}; exceptions propagate."""
    from vsloco.sim.runlog import CONFIG_NAME, LOG_NAME
    from vsloco.studies.config_io import save_run_config

    run_dir = Path(task.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    for name, text in task.files.items():
        (run_dir / name).write_text(text, encoding="utf-8")
    from vsloco.sim.config import RunConfig
    cfg = task.config
    if isinstance(cfg, RunConfig):  # config.toml says what runs: the resolved config
        cfg = save_run_config(cfg, run_dir / CONFIG_NAME)
    else:
        from vsloco.studies.config_io import save_config
        save_config(cfg, run_dir / CONFIG_NAME)
    runner = task.runner or _default_runner()
    wall0 = time.perf_counter()
    summary = runner(cfg, run_dir, progress=False)
    wall = time.perf_counter() - wall0
    if task.figures and (run_dir / LOG_NAME).exists():
        from vsloco.studies.figures import make_figures
        make_figures(run_dir / LOG_NAME, run_dir)
    extra = dict(task.post(run_dir)) if task.post is not None else {}
    return {"summary": dict(summary or {}), "wall_s": wall, "extra": extra}


def _relocated(task: _Task, run_dir: Path) -> _Task:
    """The task run in `run_dir` instead: a terrain file of its own follows it there."""
    cfg = task.config
    own = {str(Path(task.run_dir) / name) for name in task.files}
    if getattr(cfg, "terrain", None) in own:
        cfg = dataclasses.replace(cfg, terrain=str(run_dir / Path(cfg.terrain).name))
    return dataclasses.replace(task, config=cfg, run_dir=str(run_dir))


WORKER_LOG_NAME = "worker.log"


def _child(conn, task: _Task) -> None:
    # The run's own prints (solver loading, warnings) go to its folder, not between the
    # sweep's lines; at the level of file descriptors, so C code's output goes there too.
    sys.stdout.flush()
    sys.stderr.flush()
    fd = os.open(Path(task.run_dir) / WORKER_LOG_NAME, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    faulthandler.enable(file=2)  # a worker killed by a signal leaves its Python stack in worker.log
    try:
        result = execute(task)
    except BaseException as exc:  # a run that raises is reported, never re-raised in the worker
        conn.send(("error", one_line(exc)))
    else:
        conn.send(("ok", result))
    conn.close()


# --------------------------------------------------------------------------- engines


class _LocalEngine:
    """At most `jobs` worker processes, one per attempt of a run."""

    def __init__(self, jobs: int) -> None:
        self.jobs = jobs
        methods = mp.get_all_start_methods()
        self.ctx = mp.get_context("fork" if "fork" in methods else "spawn")
        self.running: dict[Any, tuple[_Task, Any, Any]] = {}

    def capacity(self) -> int:
        return self.jobs - len(self.running)

    def submit(self, task: _Task) -> None:
        parent, child = self.ctx.Pipe(duplex=False)
        # SIGTERM when this process ends, however it ends: the run saves its partial log
        proc = start_child(self.ctx, _child, (child, task), name=f"vsloco-sweep-{task.label}")
        child.close()
        self.running[proc.sentinel] = (task, proc, parent)

    def wait(self, timeout: float) -> list[tuple[_Task, str, Any]]:
        from multiprocessing.connection import wait
        if not self.running:
            return []
        handles = list(self.running) + [conn for _, _, conn in self.running.values()]
        ready = set(wait(handles, timeout))
        done = []
        for sentinel, (task, proc, conn) in list(self.running.items()):
            if sentinel not in ready and conn not in ready:
                continue
            message = None
            try:
                if conn.poll():
                    message = conn.recv()
            except (EOFError, OSError):
                message = None
            if message is None and proc.is_alive():
                continue  # readable only because it closed; the exit code follows
            proc.join()
            conn.close()
            del self.running[sentinel]
            if message is None:
                done.append((task, "error", _exit_reason(proc.exitcode)))
            else:
                done.append((task, *message))
        return done

    def close(self) -> None:
        # SIGTERM, then 5 s for an interrupted run to save its partial log, then SIGKILL
        stop([proc for _, proc, _ in self.running.values()], grace_s=5.0)
        for _, _, conn in self.running.values():
            conn.close()
        self.running.clear()


def _exit_reason(code: int | None) -> str:
    import signal
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"worker died: killed by {name}"
    return f"worker died: exit status {code} before reporting a result"


def _ray_run(task: _Task) -> dict:
    """A Ray task: run in a scratch folder on the worker, return the result and the folder's files."""
    scratch = Path(tempfile.mkdtemp(prefix=f"vsloco-{task.label}-"))
    try:
        result = execute(_relocated(task, scratch))
        files = {}
        for path in sorted(scratch.rglob("*")):
            if path.is_file():
                files[str(path.relative_to(scratch))] = path.read_bytes()
        result["files"] = files
        return result
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


class _RayEngine:
    """Ray tasks of one CPU each; failures come back as exceptions from ray.get."""

    def __init__(self, jobs: int | None, address: str | None) -> None:
        try:
            import ray
        except ImportError:
            raise SweepError("--engine ray: Ray is not installed (pip install \"vsloco[cluster]\")") from None
        self.ray = ray
        self.started = False
        if not ray.is_initialized():
            check_ray_address(address)
            kwargs: dict[str, Any] = {"address": address} if address else {"num_cpus": jobs or default_jobs()}
            self._init(kwargs)
            self.started = True
        self.remote = ray.remote(num_cpus=1, max_retries=0)(_ray_run)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.jobs = max(1, cpus)
        self.running: dict[Any, _Task] = {}

    def _init(self, kwargs: dict) -> None:
        """ray.init, with the sweep's signal handling kept: ray.init sets a SIGTERM handler of its
        own (sys.exit), undone here, and a SIGTERM while it starts becomes `Interrupted`. Its C++
        core would also install, in this process only, a SIGTERM handler that aborts the process
        (status -6): the flag of Ray's own that turns it off (RAY_DISABLE_FAILURE_SIGNAL_HANDLER,
        read when the driver connects) is set while it starts."""
        import signal
        from vsloco.sim.processes import Interrupted
        ray, handlers = self.ray, _signal_handlers()
        try:
            from ray._private import ray_constants
            flag = ray_constants.RAY_DISABLE_FAILURE_SIGNAL_HANDLER
            ray_constants.RAY_DISABLE_FAILURE_SIGNAL_HANDLER = True
        except (ImportError, AttributeError):  # another Ray: its handler stays
            ray_constants = flag = None
        try:
            ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
        except SystemExit as exc:  # Ray's own SIGTERM handler ran while it started
            _shutdown(ray)
            if exc.code != signal.SIGTERM:
                raise
            raise Interrupted(signal.SIGTERM) from None
        except Exception as exc:  # unreachable cluster, bad address
            _shutdown(ray)
            raise SweepError(f"--engine ray: cannot start or reach Ray: {one_line(exc)}") from None
        except BaseException:  # a signal while it started (Interrupted)
            _shutdown(ray)
            raise
        finally:
            _restore_signal_handlers(handlers)
            if ray_constants is not None:
                ray_constants.RAY_DISABLE_FAILURE_SIGNAL_HANDLER = flag

    def capacity(self) -> int:
        # Submitting a few more than the CPUs keeps workers busy; Ray queues the rest.
        return self.jobs - len(self.running)

    def submit(self, task: _Task) -> None:
        self.running[self.remote.remote(task)] = task

    def wait(self, timeout: float) -> list[tuple[_Task, str, Any]]:
        if not self.running:
            return []
        ready, _ = self.ray.wait(list(self.running), num_returns=1, timeout=timeout)
        done = []
        for ref in ready:
            task = self.running.pop(ref)
            try:
                result = self.ray.get(ref)
            except self.ray.exceptions.RayTaskError as exc:
                cause = getattr(exc, "cause", None)
                done.append((task, "error", one_line(cause) if isinstance(cause, BaseException)
                             else one_line(exc)))
                continue
            except self.ray.exceptions.RayError as exc:  # the worker died
                done.append((task, "error", f"worker died: {one_line(exc)}"))
                continue
            run_dir = Path(task.run_dir)
            run_dir.mkdir(parents=True, exist_ok=True)
            for name, data in result.pop("files").items():
                target = run_dir / name
                target.parent.mkdir(parents=True, exist_ok=True)
                write_atomic(target, data)
            from vsloco.sim.runlog import CONFIG_NAME
            from vsloco.studies.config_io import save_run_config
            save_run_config(task.config, run_dir / CONFIG_NAME)  # it named the worker's scratch terrain file
            done.append((task, "ok", result))
        return done

    def close(self) -> None:
        for ref in list(self.running):
            self.ray.cancel(ref, force=True)
        self.running.clear()
        if self.started:
            _shutdown(self.ray)


def _shutdown(ray) -> None:
    """Stop what ray.init started on this machine, also when it was stopped half-way: ray.shutdown,
    then SIGKILL to the processes it left under this one (its agents outlive a raylet that was
    killed while starting)."""
    from vsloco.sim.processes import descendants, kill_left
    tree = descendants()
    try:
        ray.shutdown()
    except Exception:  # nothing started: nothing to stop
        pass
    kill_left(tree)


def _signal_handlers() -> dict:
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}


def _restore_signal_handlers(handlers: dict) -> None:
    import signal
    for s, handler in handlers.items():
        if handler is not None:
            signal.signal(s, handler)


RAY_CONNECT_TIMEOUT_S = 5.0
"""s. How long a Ray address gets to accept a TCP connection (ray.init itself retries for minutes)."""


def check_ray_address(address: str | None, timeout_s: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """SweepError (one line) unless the HOST:PORT of a Ray address (or ray://HOST:PORT) accepts
    a TCP connection within `timeout_s`. None, 'auto' and 'local' are left to Ray."""
    if address is None or address.strip() in ("", "auto", "local"):
        return
    target = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = target.strip().rstrip("/").rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise SweepError(f"--address {address!r}: expected HOST:PORT (e.g. 127.0.0.1:6379)")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except socket.timeout:
        raise SweepError(f"--address {address}: no answer within {timeout_s:g} s; is the Ray cluster up?") from None
    except OSError as exc:
        raise SweepError(f"--address {address}: cannot connect ({exc.strerror or exc}); "
                         f"is the Ray cluster up?") from None


def check_engine(options: SweepOptions) -> None:
    """SweepError (one line) if the engine cannot run: Ray not installed, or its address does not
    answer. Checked before any folder is made."""
    if options.engine != "ray":
        return
    try:
        import ray
    except ImportError:
        raise SweepError("--engine ray: Ray is not installed (pip install \"vsloco[cluster]\")") from None
    if not ray.is_initialized():
        check_ray_address(options.address)


# --------------------------------------------------------------------------- the sweep


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    else:
        out[prefix] = value


def varying_keys(configs: Sequence[Any]) -> dict[str, list[Any]]:
    """Dotted configuration keys whose values differ between `configs`, with each config's value."""
    from vsloco.studies.config_io import config_to_dict
    flat = []
    for cfg in configs:
        d: dict[str, Any] = {}
        _flatten("", config_to_dict(cfg), d)
        flat.append(d)
    keys = sorted({k for d in flat for k in d})
    return {k: [d.get(k) for d in flat] for k in keys
            if len({json.dumps(d.get(k), sort_keys=True) for d in flat}) > 1}


def markdown_cell(value: Any) -> str:
    """A summary value as a cell of a study's markdown table: '-' for None, yes/no, 4 digits."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def markdown_table(heads, body) -> list[str]:
    """The lines of a markdown table: the header `heads`, its rule, one row per list of cells."""
    return ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads),
            *("| " + " | ".join(cells) + " |" for cells in body)]


def _cell(value: Any) -> Any:
    from vsloco.sim.runlog import jsonable
    value = jsonable(value)
    if value is None:
        return ""
    if isinstance(value, (list, dict)):
        return json.dumps(value, separators=(",", ":"))
    return value


def write_table(rows: Iterable[Mapping[str, Any]], path: Path) -> Path:
    """The rows as CSV (columns: the union of the rows' keys in first-seen order; lists and
    tables as JSON text, None as empty), written atomically."""
    rows = list(rows)
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _cell(row.get(k)) for k in columns})
    return write_atomic(Path(path), buf.getvalue())


def read_table(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def results_frame(path: Path | str, table_name: str = RESULTS_NAME) -> "pandas.DataFrame":
    """A sweep's results table (`path`: the CSV, or the sweep's folder holding `table_name`) as a
    pandas DataFrame (`pip install "vsloco[analysis]"`), one row per run: numbers and booleans
    typed by pandas, empty cells missing, and the columns `write_table` wrote as JSON (lists,
    tables) decoded."""
    try:
        import pandas as pd
    except ModuleNotFoundError:
        raise ModuleNotFoundError('vsloco.studies.sweep.results_frame needs pandas: '
                                  'pip install "vsloco[analysis]"') from None
    path = Path(path)
    frame = pd.read_csv(path / table_name if path.is_dir() else path)
    for column in frame.columns:
        cells = frame[column].dropna()
        if len(cells) and all(isinstance(c, str) and c[:1] in "[{" for c in cells):
            frame[column] = [json.loads(c) if isinstance(c, str) else None for c in frame[column]]
    return frame


class _Bar:
    """The sweep's progress line: runs done, failed, running, time left (tqdm on stderr)."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.bar = None
        if enabled and total:
            from tqdm import tqdm
            tqdm.monitor_interval = 0  # no monitor thread in a process that forks workers
            tty = bool(getattr(sys.stderr, "isatty", lambda: False)())
            # a log file gets a line every 30 s, not a redraw every 0.1 s
            # shutil falls back to 80 x 24 where a terminal reports a size of 0 (tqdm then
            # hides the bar)
            size = shutil.get_terminal_size()
            self.bar = tqdm(total=total, unit="run", desc="sweep", file=sys.stderr,
                            ncols=size.columns, nrows=size.lines,
                            mininterval=0.5 if tty else 30.0,
                            bar_format="{desc}: {n_fmt}/{total_fmt} done{postfix} "
                                       "[{elapsed}<{remaining}, {rate_fmt}]")

    def update(self, done: int, failed: int, running: int) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(f"{failed} failed, {running} running", refresh=False)
            self.bar.update(done - self.bar.n)

    def write(self, text: str, log: Callable[[str], None]) -> None:
        if self.bar is not None and log is print:
            self.bar.write(text, file=sys.stdout)
        else:
            log(text)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_sweep(runs: Sequence[SweepRun], out_dir: Path | str, options: SweepOptions = SweepOptions(),
              *, runner: RunFn | None = None, post: PostFn | None = None,
              describe: Callable[[str, dict, dict], str] | None = None,
              log: Callable[[str], None] = print, table_name: str = RESULTS_NAME) -> SweepResult:
    """Run every run of `runs` not already complete into out_dir/<label>/, on options.engine,
    and write the results table out_dir/<table_name>.

    `runner` replaces `vsloco.sim.runner.run` (stand-ins in tests); `post(run_dir)` adds summary
    fields, computed on the worker. `describe(label, summary, row)` gives the line logged when a
    run ends ok (default: its wall time); a run that ended in error is logged with its attempts
    and reason.

    Table columns: label, status ('ok' or 'error'), reused (complete from an earlier sweep),
    attempts, wall_s (the run's wall time, figures excluded), error (one-line reason), run_dir,
    `config.<key>` for each configuration key that varies between the runs, the runs' tags,
    then every summary field (tables flattened to dotted names).

    The sweep holds out_dir as its only writer (`vsloco.sim.folders.hold`: FolderBusy, one
    line, if another process does). SIGINT or SIGTERM stops its workers (SIGTERM, 5 s to save
    their partial logs, then SIGKILL; a Ray engine's tasks are cancelled) and raises
    `vsloco.sim.processes.Interrupted`."""
    out_dir = Path(out_dir)
    labels = [r.label for r in runs]
    if len(set(labels)) != len(labels):
        raise SweepError("sweep: run labels must be unique")
    check_engine(options)  # before any folder is made
    with hold(out_dir, "a vsloco sweep"):
        return _run_held(runs, out_dir, options, runner, post, describe, log, table_name)


def _run_held(runs: Sequence[SweepRun], out_dir: Path, options: SweepOptions, runner: RunFn | None,
              post: PostFn | None, describe: Callable[[str, dict, dict], str] | None,
              log: Callable[[str], None], table_name: str) -> SweepResult:
    varying = varying_keys([r.config for r in runs])
    rows: dict[str, dict[str, Any]] = {}
    summaries: dict[str, dict | None] = {}
    todo: deque[_Task] = deque()
    attempts: dict[str, int] = {}
    digests: dict[str, str] = {}

    def base_row(k: int, run: SweepRun) -> dict[str, Any]:
        row: dict[str, Any] = {"label": run.label, "status": None, "reused": False, "attempts": 0,
                               "wall_s": None, "error": None, "run_dir": run.label}
        row.update({f"config.{key}": values[k] for key, values in varying.items()})
        row.update(run.tags)
        return row

    for k, run in enumerate(runs):
        run_dir = out_dir / run.label
        run_dir.mkdir(parents=True, exist_ok=True)
        for name, text in run.files.items():  # the hash reads a terrain file the config names
            (run_dir / name).write_text(text, encoding="utf-8")
        digests[run.label] = digest = config_hash(run.config)
        rows[run.label] = base_row(k, run)
        done = complete_summary(run_dir, digest)
        if done is not None:
            summaries[run.label] = done
            rows[run.label].update(status="ok", reused=True, attempts=done.get("sweep_attempts"),
                                   wall_s=done.get(WALL_KEY))
            _flatten("", done, rows[run.label])
            continue
        attempts[run.label] = 0
        todo.append(_Task(run.label, run.config, str(run_dir), dict(run.files), options.figures,
                          runner, post))

    table = out_dir / table_name
    n_reused = len(runs) - len(todo)
    if n_reused:
        log(f"sweep: {n_reused} of {len(runs)} runs already complete in {out_dir}, not run again")
    if not todo:
        write_table(rows.values(), table)
        return SweepResult(rows, summaries, table, out_dir)

    with Signals():  # a signal raises Interrupted here; the engine's close stops the workers
        return _engine_loop(runs, out_dir, options, runner, log, describe, rows, summaries, todo,
                            attempts, digests, table)


def _engine_loop(runs, out_dir, options, runner, log, describe, rows, summaries, todo, attempts,
                 digests, table) -> SweepResult:
    jobs = options.jobs or default_jobs()
    if options.engine == "ray":
        engine: Any = _RayEngine(options.jobs, options.address)
    else:
        _preload(runner)
        engine = _LocalEngine(jobs)
    bar = _Bar(len(todo), options.progress)
    finished = failed = 0
    index = {r.label: k for k, r in enumerate(runs)}
    try:
        while todo or engine.running:
            while todo and engine.capacity() > 0:
                task = todo.popleft()
                attempts[task.label] += 1
                engine.submit(task)
            bar.update(finished, failed, len(engine.running))
            for task, status, payload in engine.wait(timeout=1.0):
                label = task.label
                row = rows[label]
                row["attempts"] = attempts[label]
                run_dir = Path(task.run_dir)
                if status != "ok":
                    if attempts[label] <= options.retries:
                        bar.write(f"  {label}: attempt {attempts[label]} failed ({payload}); retrying", log)
                        todo.append(task)
                        continue
                    failed += 1
                    finished += 1
                    row.update(status="error", error=payload)
                    summaries[label] = None
                    from vsloco.sim.runlog import SUMMARY_NAME
                    # a summary.json from the failed attempt must not pass for a finished run
                    (run_dir / SUMMARY_NAME).unlink(missing_ok=True)
                    write_atomic(run_dir / ERROR_NAME, json.dumps(
                        {"status": "error", "reason": payload, "attempts": attempts[label],
                         HASH_KEY: digests[label]}, indent=2) + "\n")
                else:
                    finished += 1
                    summary = {**payload["summary"], **payload["extra"], HASH_KEY: digests[label],
                               WALL_KEY: payload["wall_s"], "sweep_attempts": attempts[label]}
                    from vsloco.sim.runlog import SUMMARY_NAME, write_summary
                    (run_dir / ERROR_NAME).unlink(missing_ok=True)
                    write_summary(run_dir / SUMMARY_NAME, summary)  # atomic, and written last
                    summaries[label] = json.loads((run_dir / SUMMARY_NAME).read_text(encoding="utf-8"))
                    row.update(status="ok", wall_s=payload["wall_s"])
                    _flatten("", summaries[label], row)
                if row["status"] != "ok":
                    line = f"ERROR after {row['attempts']} attempts: {row['error']}"
                elif describe is not None:
                    line = describe(label, summaries[label], row)
                else:
                    line = "ok" + (f" | {row['wall_s']:.0f} s wall" if row["wall_s"] is not None else "")
                bar.write(f"[{index[label] + 1}/{len(runs)}] {label}: {line}", log)
                bar.update(finished, failed, len(engine.running))
                write_table(rows.values(), table)  # a killed sweep leaves the table of what ended
    finally:
        bar.close()
        engine.close()
    write_table(rows.values(), table)
    if failed:
        log(f"sweep: {failed} of {len(runs)} runs failed (status error in {table})")
    return SweepResult(rows, summaries, table, out_dir)


def _preload(runner: RunFn | None) -> None:
    """Import the runner before forking, so each worker starts with DART and the controller loaded."""
    if runner is None and mp.get_start_method(allow_none=True) in (None, "fork"):
        try:
            _default_runner()
        except ImportError:
            pass  # each worker reports it as its run's error
