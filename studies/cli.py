"""The `vsloco` command.

    vsloco sim [--scenario stand|walk] [--duration S] [--mode high|low|variable]
               [--terrain flat|steps|FILE.toml] [--distance M] [--no-touchdown-adaptation]
               [--config FILE] [--set KEY=VALUE ...] [--out DIR] [--seed N] [--no-progress]
               [--no-figures] [--replay]
    vsloco replay RUN_DIR [--out FILE] [--spawn]
    vsloco generate | verify [--instances N] | bench [--json FILE] [--instances N] [--sweep | --closed-loop]
    vsloco profile [--mode M] [--terrain T] [--duration S] [--config FILE] [--set KEY=VALUE ...] [--json FILE]
    vsloco study NAME [--out DIR] [--duration S] [--config FILE] [--set KEY=VALUE ...] [--seed N] [--no-progress] [--no-figures]
                 [--figures] [--engine local|ray] [--jobs N] [--address ADDR] [--n N] [--quick]
                 [--modes LABELS] [--reference DIR] [--replay] [--publish [--docs DOCS] [--page NAME]]
                 (`vsloco study --help` lists the studies)
    vsloco report [DIR...] [--docs DOCS] [--page NAME] [--check]   (results pages: vsloco.studies.publish)
    vsloco falls DIR... [--out DIR]
    vsloco config [KEY] [--config FILE] [--set KEY=VALUE ...]
    vsloco --version

Exit status: 0 success, 1 a run stopped by its last safety gate (a non-finite torque; the log is
kept) or `vsloco report --check` found a page not made with the code of now, 2 bad input (one
line on stderr, "vsloco: error: ..."), 130 interrupted (Ctrl-C), 143 terminated (SIGTERM; the
partial log is kept either way).
Flags and `--set` override the `--config` TOML file, which overrides the defaults of `RunConfig`;
a flag and a `--set` of the same key together are refused (exit 2). `vsloco config` lists every
key `--set` takes, with its unit, default, range and docstring.
Heavy modules (the DART runner, solvers) are imported inside the commands, so `--help` and
input errors are fast and do not need DART.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import shutil
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any, Collection, Sequence

from vsloco.studies.experiments import STUDIES, study_module  # the registry (no study imported)

PROG = "vsloco"
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
EXIT_RUN_STOPPED = 1


class BadInput(Exception):
    """Input the CLI rejects before running anything; the message is one line."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block): 'vsloco: error: ...', status 2. An
    `epilog_fn` writes the epilog when the help is asked for (the study listing imports the
    study modules, which the other commands do not need)."""

    epilog_fn: Any = None
    command_names: tuple[str, ...] = ()

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{PROG}: error: {' '.join(message.split())}\n")

    def format_help(self) -> str:
        if self.epilog_fn is not None:
            self.epilog = self.epilog_fn()
        return super().format_help()


def version_text() -> str:
    """'vsloco X.Y.Z', and the git commit when run from a checkout ("-dirty": the code differs from it)."""
    from importlib.metadata import PackageNotFoundError, version

    from vsloco.studies.publish import git_commit
    try:
        text = f"{PROG} {version('vsloco')}"
    except PackageNotFoundError:
        text = f"{PROG} (not installed)"
    commit = git_commit(Path(__file__).resolve().parent)
    return text + (f" (git {commit})" if commit else "")


class _Version(argparse.Action):
    """--version: the text is made only when asked for (it may call git)."""

    def __init__(self, option_strings, dest, help=None) -> None:  # noqa: A002 (argparse's name)
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help=help)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(version_text())
        parser.exit(0)


def _fail(message: str) -> int:
    print(f"{PROG}: error: {' '.join(str(message).split())}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _number(kind: type, minimum: float, what: str, maximum: float | None = None):
    """An argparse type: `kind` parsed from text, at least `minimum` and at most `maximum`
    (NaN rejected; an integer of more than 19 digits is refused before it is converted)."""
    def parse(text: str):
        if len(text.strip().lstrip("+-")) > 19 and kind is int:
            raise argparse.ArgumentTypeError(f"not {what} of at most 19 digits: {text[:20]}...")
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {what}: {text[:40]!r}") from None
        if not value >= minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {text}")
        if maximum is not None and not value <= maximum:
            raise argparse.ArgumentTypeError(f"must be at most {maximum:g}, got {text}")
        return value
    return parse


_non_negative_float = _number(float, 0.0, "a number")
_positive_int = _number(int, 1, "an integer")
MAX_INSTANCES = 10_000
"""Most random instances per formulation for verify and bench (the defaults are 200 and 100;
cvxpy takes about a second per instance of the largest formulation)."""
MAX_SEED = 2**63 - 1
"""Largest --seed (the range of the `seed` field)."""
_instances = _number(int, 1, "an integer", MAX_INSTANCES)
_seed = _number(int, 0, "an integer", MAX_SEED)


PROFILE_DURATION_S = 8.0
"""s. Simulated time of `vsloco profile` unless --duration or --set duration says otherwise."""

SET_HELP = ("override one configuration key (dotted, e.g. controller.cartesian_stiffness.kz_late_swing"
            "=30000; the value is read as TOML, else as text); repeatable; `vsloco config` lists the keys")


ROBOT_HELP = ("robot file: centauro (default, shipped), centauro_erd (example-robot-data's description; "
              "pip install \"vsloco[robots]\"); `vsloco config robot` lists them")


def build_parser() -> argparse.ArgumentParser:
    from vsloco.sim.scenarios import MODES, SCENARIOS

    parser = _Parser(prog=PROG, description="Variable-stiffness quadruped locomotion "
                     "(Zhao et al. 2022) in simulation.")
    parser.add_argument("--version", action=_Version, help="the version (and git commit, in a checkout)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    sim = sub.add_parser("sim", help="run one closed-loop simulation, leave a run folder")
    sim.add_argument("--scenario", choices=SCENARIOS, default=None,
                     help="scenario (default: the config's, 'walk')")
    sim.add_argument("--robot", default=None, metavar="NAME", help=ROBOT_HELP)
    sim.add_argument("--duration", type=_non_negative_float, default=None, metavar="S",
                     help="simulated time in seconds")
    sim.add_argument("--mode", choices=MODES, default=None,
                     help="pitch-joint stiffness mode (default: the config's, 'variable')")
    sim.add_argument("--terrain", default=None, metavar="flat|steps|FILE.toml",
                     help="built-in terrain name or a TOML terrain file")
    sim.add_argument("--distance", type=_non_negative_float, default=None, metavar="M",
                     help="goal walking distance on flat ground in metres (walk scenario)")
    sim.add_argument("--no-touchdown-adaptation", action="store_true",
                     help="ignore contact events in the planner (Sec. 4.2.2.3)")
    sim.add_argument("--config", type=Path, default=None, metavar="FILE",
                     help="TOML file overriding the default configuration")
    sim.add_argument("--set", action="append", default=None, metavar="KEY=VALUE", dest="set_",
                     help=SET_HELP)
    sim.add_argument("--out", type=Path, default=None, metavar="DIR",
                     help="run folder (default runs/<scenario>-<YYYYmmdd-HHMMSS>/)")
    sim.add_argument("--seed", type=_seed, default=None, metavar="N", help="random seed")
    sim.add_argument("--no-progress", action="store_true", help="no progress bar")
    sim.add_argument("--no-figures", action="store_true", help="do not draw the PNG figures")
    sim.add_argument("--replay", action="store_true",
                     help="also write the Rerun replay (replay.rrd) into the run folder (needs vsloco[replay])")
    sim.set_defaults(func=cmd_sim)

    rep = sub.add_parser("replay", help="write a run's Rerun replay (RUN_DIR/replay.rrd): the robot in 3D, "
                         "forces, footholds and traces on one timeline (needs vsloco[replay])")
    rep.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder (holding log.npz)")
    rep.add_argument("--out", type=Path, default=None, metavar="FILE",
                     help="where to write the replay (default RUN_DIR/replay.rrd)")
    rep.add_argument("--spawn", action="store_true", help="open the Rerun viewer on the replay")
    rep.set_defaults(func=cmd_replay)

    falls = sub.add_parser("falls", help="fall reports of the fallen runs under DIR... and the table of "
                           "causes (falls.md, falls.json)")
    falls.add_argument("dirs", type=Path, nargs="+", metavar="DIR",
                       help="a run folder, or a folder holding run folders (a study)")
    falls.add_argument("--out", type=Path, default=None, metavar="DIR",
                       help="where to write falls.md and falls.json (default: the first DIR)")
    falls.set_defaults(func=cmd_falls)

    gen = sub.add_parser("generate", help="generate and build the C code of every formulation")
    gen.set_defaults(func=cmd_generate)

    ver = sub.add_parser("verify", help="check every formulation against cvxpy")
    ver.add_argument("--instances", type=_instances, default=None, metavar="N",
                     help="random instances per formulation")
    ver.add_argument("--run", type=Path, action="append", default=None, metavar="DIR",
                     help="also verify the solver instances recorded in a walk run's folder "
                          "(solver_instances.npz); repeatable")
    ver.set_defaults(func=cmd_verify)

    bench = sub.add_parser("bench", help="time the generated solvers")
    bench.add_argument("--json", type=Path, default=None, metavar="FILE",
                       help="also write the timings as JSON")
    bench.add_argument("--instances", type=_number(int, 2, "an integer", MAX_INSTANCES), default=None,
                       metavar="N",
                       help="random instances per formulation")
    bench.add_argument("--sweep", action="store_true",
                       help="instead: runs per hour of the sweep engines (local 1 and 2 jobs, local Ray) "
                            "on a batch of short flat walks (--instances: the batch size, default 6)")
    bench.add_argument("--closed-loop", action="store_true",
                       help="instead: real-time factor and control tick median/p99 of a short steps walk "
                            "per mode (high, variable), beside the solver table")
    bench.set_defaults(func=cmd_bench)

    prof = sub.add_parser("profile", help="run a short walk and split its loop's wall time into physics, "
                          "impedance, contact, estimator, planner and MPC, IK, QP, model, logging")
    prof.add_argument("--scenario", choices=SCENARIOS, default=None, help="scenario (default 'walk')")
    prof.add_argument("--robot", default=None, metavar="NAME", help=ROBOT_HELP)
    prof.add_argument("--duration", type=_number(float, 0.01, "a number"), default=None, metavar="S",
                      help="simulated time in seconds, at least 0.01 (default 8)")
    prof.add_argument("--mode", choices=MODES, default=None, help="pitch-joint stiffness mode (default 'variable')")
    prof.add_argument("--terrain", default=None, metavar="flat|steps|FILE.toml",
                      help="built-in terrain name or a TOML terrain file (default steps)")
    prof.add_argument("--config", type=Path, default=None, metavar="FILE",
                      help="TOML file overriding the default configuration")
    prof.add_argument("--set", action="append", default=None, metavar="KEY=VALUE", dest="set_", help=SET_HELP)
    prof.add_argument("--seed", type=_seed, default=None, metavar="N", help="random seed")
    prof.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the breakdown as JSON")
    prof.set_defaults(func=cmd_profile, distance=None, no_touchdown_adaptation=False,
                      flag_defaults={"duration": PROFILE_DURATION_S, "terrain": "steps"})

    study = sub.add_parser("study", help=f"run a named study as a sweep ({', '.join(STUDY_NAMES)}; "
                           "`vsloco study --help` says what each does, its runs and time)",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    study.epilog_fn = study_listing
    study.add_argument("name", metavar="NAME", help="study name (listed below)")
    study.add_argument("--out", type=Path, default=None, metavar="DIR",
                       help="study folder (default runs/study-<name>-<YYYYmmdd-HHMMSS>/)")
    study.add_argument("--duration", type=_non_negative_float, default=None, metavar="S",
                       help="simulated time limit of each run in seconds")
    study.add_argument("--config", type=Path, default=None, metavar="FILE",
                       help="TOML file overriding the default configuration of every run")
    study.add_argument("--set", action="append", default=None, metavar="KEY=VALUE", dest="set_",
                       help=SET_HELP)
    study.add_argument("--seed", type=_seed, default=None, metavar="N", help="random seed")
    study.add_argument("--robot", default=None, metavar="NAME", help=ROBOT_HELP)
    study.add_argument("--no-progress", action="store_true", help="no progress bar")
    study.add_argument("--no-figures", action="store_true", help="do not draw the PNG figures")
    study.add_argument("--figures", action="store_true",
                       help="also draw each run's own figures and GIF (off in a study: they can take "
                            "longer than a short run)")
    study.add_argument("--engine", choices=("local", "ray"), default="local",
                       help="where the runs go: 'local' (a process pool, default) or 'ray' (a Ray "
                            "cluster; pip install \"vsloco[cluster]\")")
    study.add_argument("--jobs", type=_positive_int, default=None, metavar="N",
                       help="runs at once (local), or CPUs of a local Ray instance (default: the cores)")
    study.add_argument("--address", default=None, metavar="ADDR",
                       help="Ray cluster address (default: start a local Ray instance)")
    study.add_argument("--n", type=_positive_int, default=None, metavar="N",
                       help="runs per mode (the studies that take it: listed below)")
    study.add_argument("--quick", action="store_true",
                       help="a smoke test: a few short runs (the studies that take it: listed below)")
    study.add_argument("--modes", default=None, metavar="LABELS",
                       help="comma-separated mode labels to run, of variable,high,low,variable_no_adaptation "
                            "(the studies that take it: listed below)")
    study.add_argument("--reference", type=Path, default=None, metavar="DIR",
                       help="take the modes not run from this earlier study folder (same --n and --seed), "
                            "to compare a variant with runs already made (the studies that take it: listed below)")
    study.add_argument("--replay", action="store_true",
                       help="write each run's Rerun replay into its folder (needs vsloco[replay]); "
                            "a study writes none unless asked")
    _publish_flags(study)
    study.add_argument("--publish", action="store_true",
                       help="when the study has finished, write its results page into DOCS/results/ "
                            "(as `vsloco report DIR` does)")
    study.set_defaults(func=cmd_study)

    report = sub.add_parser("report", help="results pages in docs/results/ from finished study folders "
                            "(nothing re-run), with the command, code version, date and machine each was made with")
    report.add_argument("folders", type=Path, nargs="*", metavar="DIR",
                        help="a finished study folder (none: only re-stamp the pages and rewrite the index)")
    _publish_flags(report)
    report.add_argument("--check", action="store_true",
                        help="say whether each page was made with the code of now; write nothing; "
                             "exit 1 if a page is stale or cannot be told")
    report.set_defaults(func=cmd_report)

    config = sub.add_parser("config", help="print the resolved configuration: every key --set and --config "
                            "take, with its value, unit, default, range and docstring")
    config.add_argument("key", nargs="?", default=None, metavar="KEY",
                        help="only this dotted key (e.g. sim.physics_dt) or section (e.g. controller.gains)")
    config.add_argument("--config", type=Path, default=None, metavar="FILE",
                        help="TOML file overriding the default configuration")
    config.add_argument("--set", action="append", default=None, metavar="KEY=VALUE", dest="set_", help=SET_HELP)
    config.set_defaults(func=cmd_config)
    parser.command_names = tuple(sub.choices)
    return parser


def _publish_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--docs", type=Path, default=None, metavar="DOCS",
                        help="the docs folder whose results/ gets the pages (default: docs/ of the "
                             "checkout vsloco runs from, else ./docs)")
    parser.add_argument("--page", default=None, metavar="NAME",
                        help="the page's name (default: the study's, with -seed<N> for a seed other than 0)")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2, already printed)
        return int(exc.code or 0)
    args.argv = argv  # the command as typed (a study records it)
    if args.command is None:
        *most, last = parser.command_names
        return _fail(f"a command is required: {', '.join(most)} or {last} (see vsloco --help)")
    from vsloco.sim.processes import Signals, exit_status
    try:
        with Signals():  # SIGINT/SIGTERM: Interrupted, said in one line below; a second one is ignored
            return int(args.func(args))
    except BadInput as exc:
        return _fail(str(exc))
    except KeyboardInterrupt as exc:  # outside the parts that say what they kept
        print(f"{PROG}: interrupted", file=sys.stderr)
        return exit_status(exc)


def console_main() -> int:
    """The `vsloco` program: `main`, with a signal that comes while the process starts or ends
    (outside the commands' own handling) ending it at once with 128 + its number, or ignored
    once the command is done, so no traceback and no other exit status. An interrupted command
    (its children stopped, its files written) exits without the interpreter's shutdown, where a
    library stopped half-way (Ray) can still crash the process and replace its status."""
    from vsloco.sim.processes import exit_at_once_on_signals, exit_now, ignore_signals
    exit_at_once_on_signals()
    status = main()
    ignore_signals()
    if status > 128:
        exit_now(status)
    return status


# --------------------------------------------------------------------------- sim


def resolve_config(args: argparse.Namespace):
    """The run's `RunConfig`: defaults < --config FILE < --set < flags. Raises BadInput."""
    from vsloco.studies.config_io import ConfigError, find_key, load_config, load_run_config

    overrides: dict[str, Any] = set_overrides(args.set_)
    flags = {f"--{key}": (key, getattr(args, key))
             for key in ("robot", "scenario", "mode", "terrain", "duration", "seed")}
    flag_keys = (("--distance", "distance", args.distance),
                 ("--no-touchdown-adaptation", "touchdown_adaptation",
                  False if args.no_touchdown_adaptation else None))
    for flag, name, value in flag_keys:
        if value is None:
            continue
        key = find_key(name)
        if key is None:
            raise BadInput(f"{flag}: the configuration has no '{name}' key yet")
        flags[flag] = (key, value)
    overrides |= flag_overrides(flags, overrides)
    for key, value in getattr(args, "flag_defaults", {}).items():  # a command's own defaults (profile)
        overrides.setdefault(key, value)
    try:
        cfg = load_config(args.config, overrides)
    except ConfigError as exc:
        raise BadInput(str(exc)) from None
    walk_only = [flag for flag, _, value in flag_keys if value is not None]
    if cfg.scenario != "walk" and walk_only:
        raise BadInput(f"{walk_only[0]}: only a walk takes it, the scenario is {cfg.scenario!r}")
    terrain = check_terrain(cfg.terrain)
    if terrain != cfg.terrain:
        overrides["terrain"] = terrain
    try:  # the file and flags again, resolved with the keys they set (sim.resolve)
        return load_run_config(args.config, overrides)
    except ConfigError as exc:
        raise BadInput(str(exc)) from None


def _terrain_module() -> ModuleType | None:
    return _optional_module("vsloco.sim.terrain")


def _terrain_error_types() -> tuple[type[BaseException], ...]:
    mod = _terrain_module()
    err = getattr(mod, "TerrainError", None) if mod is not None else None
    return (err,) if isinstance(err, type) and issubclass(err, BaseException) else ()


def check_terrain(spec: str) -> str:
    """Load the terrain once before the run, so a bad name or file is input error, not a crash
    mid-run. A file comes back as an absolute path: the saved config then repeats the run
    from any folder. Raises BadInput with the loader's one-line message."""
    mod = _terrain_module()
    if mod is None:
        raise BadInput("the terrain loader (vsloco.sim.terrain) is not available yet")
    try:
        mod.get_terrain(spec)
    except (ValueError, OSError) as exc:  # TerrainError is a ValueError
        raise BadInput(" ".join(str(exc).split()) or f"terrain {spec!r}: cannot be loaded") from None
    path = Path(spec)
    return str(path.resolve()) if path.is_file() else spec


def default_out_dir(scenario: str, root: Path = Path("runs")) -> Path:
    base = root / f"{scenario}-{time.strftime('%Y%m%d-%H%M%S')}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = base.with_name(f"{base.name}-{k}")
    return out


def cmd_sim(args: argparse.Namespace) -> int:
    cfg = resolve_config(args)
    if args.replay:
        _replay("rerun_module")  # a missing SDK is said before the run, not after it
    runner = _optional_module("vsloco.sim.runner")
    if runner is None:
        return _fail("the simulation runner (vsloco.sim.runner) is not available yet")
    try:
        if hasattr(runner, "check_start_state"):
            runner.check_start_state(cfg)
    except runner.SetupError as exc:
        raise BadInput(f"config: {exc}") from None
    out_dir = args.out if args.out is not None else default_out_dir(cfg.scenario)
    with writing_into(out_dir, "vsloco sim", fresh=True):
        return _sim_into(out_dir, cfg, args, runner)


def _sim_into(out_dir: Path, cfg, args: argparse.Namespace, runner: ModuleType) -> int:
    """The run, its figures and replay, in the folder `out_dir` this process holds."""
    from vsloco.sim.processes import exit_status
    from vsloco.sim.runlog import CONFIG_NAME, LOG_NAME
    from vsloco.studies.config_io import save_run_config

    try:
        cfg = save_run_config(cfg, out_dir / CONFIG_NAME)  # resolved already: saved as it runs
    except OSError as exc:  # a read-only or full folder
        raise BadInput(f"--out: cannot write into {out_dir}: {exc.strerror or exc}") from None
    terrain_errors = _terrain_error_types()
    try:
        summary = runner.run(cfg, out_dir, progress=not args.no_progress)
    except KeyboardInterrupt as exc:
        print(f"interrupted: partial log in {out_dir}", file=sys.stderr)
        return exit_status(exc)
    except NotImplementedError as exc:
        return _fail(str(exc) or f"scenario {cfg.scenario!r} is not implemented yet")
    except terrain_errors as exc:  # the world builder may reject a terrain the loader accepted
        return _fail(f"terrain: {exc}")

    figures: list[Path] = []
    log_path = out_dir / LOG_NAME
    if not args.no_figures and log_path.exists():
        from vsloco.studies.figures import make_figures
        try:
            figures = make_figures(log_path, out_dir)
        except KeyboardInterrupt as exc:  # the GIF's process is stopped with it
            print(f"interrupted while drawing figures: log in {out_dir}", file=sys.stderr)
            return exit_status(exc)
    print(format_summary(summary or {}, out_dir, len(figures)))
    if args.replay and log_path.exists():
        print(f"replay: {_write_replay(out_dir)}")
    if summary and summary.get("stop_reason", "").startswith("non-finite torque"):
        print(f"{PROG}: the run stopped: {summary['stop_reason']} (log kept in {out_dir})", file=sys.stderr)
        return EXIT_RUN_STOPPED
    return 0


@contextlib.contextmanager
def writing_into(out_dir: Path, command: str, fresh: bool):
    """Hold `out_dir` (created) as its only writer while the block runs (`vsloco.sim.folders.hold`);
    with `fresh`, a folder that already holds files (another run's log, figures or GIF) is
    refused rather than mixed with this run's. Raises BadInput: another live process holds the
    folder (named), it is not empty, or it cannot be made or written."""
    from vsloco.sim.folders import LOCK_NAME, FolderBusy, hold
    if out_dir.exists() and not out_dir.is_dir():
        raise BadInput(f"--out: {out_dir} is a file, not a folder")
    stack = contextlib.ExitStack()
    try:
        folder = stack.enter_context(hold(out_dir, command))
    except FolderBusy as exc:
        raise BadInput(f"--out: {exc}") from None
    except OSError as exc:  # a folder this user cannot make or write in
        raise BadInput(f"--out: cannot create or write in {out_dir}: {exc.strerror or exc}") from None
    with stack:
        if fresh and any(p.name != LOCK_NAME for p in folder.iterdir()):
            raise BadInput(f"--out: {out_dir} is not an empty folder (another run's files would sit "
                           f"beside this one's); choose a new folder")
        yield folder


def format_summary(summary: dict[str, Any], out_dir: Path, n_figures: int = 0) -> str:
    """A few human lines: what ran, whether it fell, drift, speed, where the folder is."""
    def num(key: str, fmt: str) -> str:
        value = summary.get(key)
        return format(value, fmt) if isinstance(value, (int, float)) else "?"

    fell = summary.get("fell")
    if fell:
        reason = summary.get("fall_reason") or "fall"
        outcome = f"FELL at t = {num('duration_s', '.2f')} s ({reason})"
    elif fell is None:
        outcome = "fall status unknown"
    else:
        outcome = f"no fall in {num('duration_s', '.2f')} s"
    head = (f"{summary.get('scenario', '?')} | mode {summary.get('mode', '?')} | "
            f"terrain {summary.get('terrain', '?')}: {outcome}")
    speed = (f"real-time factor {num('realtime_factor', '.2f')}x | "
             f"control tick median {num('control_tick_median_ms', '.2f')} ms | "
             f"solver failures {summary.get('solver_failures', '?')}")
    if "distance_m" in summary:  # a walk
        stats = (f"success {summary.get('success')} | distance {num('distance_m', '.3f')} m | "
                 f"height gain {num('base_height_gain_m', '.3f')} m | touchdowns "
                 f"{summary.get('touchdowns')} ({summary.get('early_touchdowns')} early, "
                 f"{summary.get('late_touchdowns')} late, {summary.get('step_up_reflexes', 0)} step-up) | "
                 f"peak touchdown force "
                 f"{num('peak_touchdown_force_N', '.0f')} N | pitch tracking RMS "
                 f"{num('joint_tracking_rms_rad', '.4f')} rad\n{speed}")
    else:
        stats = f"max base drift {num('base_max_drift_m', '.3g')} m | {speed}"
    figs = f" ({n_figures} figures)" if n_figures else ""
    return f"{head}\n{stats}\nrun folder: {out_dir}{figs}"


# --------------------------------------------------------------------------- config


def cmd_config(args: argparse.Namespace) -> int:
    from vsloco.studies.config_io import ConfigError, describe_config, load_run_config
    overrides = set_overrides(args.set_)
    try:
        cfg = load_run_config(args.config, overrides)
        defaults = load_run_config(None, {})
        text = describe_config(cfg, defaults, args.key)
    except ConfigError as exc:
        raise BadInput(str(exc)) from None
    print(text)
    return 0


# --------------------------------------------------------------------------- replay


def _replay(function: str, *args: Any) -> Any:
    """Call vsloco.studies.replay.`function`; its ReplayError (the SDK missing, a folder with
    no usable log) is bad input: one line, exit 2."""
    from vsloco.studies import replay
    try:
        return getattr(replay, function)(*args)
    except replay.ReplayError as exc:
        raise BadInput(str(exc)) from None


def _write_replay(run_dir: Path, out: Path | None = None) -> Path:
    return _replay("write_replay", run_dir, out)


def write_replays(study_dir: Path) -> list[Path]:
    """The replay of every run folder (a folder holding a log) under a study's folder."""
    from vsloco.sim.runlog import LOG_NAME
    return [_write_replay(log.parent) for log in sorted(study_dir.glob(f"**/{LOG_NAME}"))]


def cmd_falls(args: argparse.Namespace) -> int:
    for d in args.dirs:
        if not d.is_dir():
            return _fail(f"DIR: {d} is not a folder")
    from vsloco.studies import fall_causes
    if not fall_causes.run_folders(args.dirs):
        return _fail(f"DIR: no run folder (log.npz and summary.json) under {' '.join(map(str, args.dirs))}")
    out = args.out if args.out is not None else args.dirs[0]
    if out.exists() and not out.is_dir():
        return _fail(f"--out: {out} is not a folder")
    from vsloco.sim.runlog import DamagedFileError
    try:
        data = fall_causes.collect(args.dirs)  # a damaged log or summary: one line naming it
    except DamagedFileError as exc:
        return _fail(str(exc))
    try:
        fall_causes.write_falls(args.dirs, out, data=data)
    except OSError as exc:
        return _fail(f"--out: cannot write into {out}: {exc.strerror or exc}")
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    _replay("rerun_module")
    if not args.run_dir.is_dir():
        raise BadInput(f"RUN_DIR: {args.run_dir} is not a folder")
    if args.out is not None and args.out.is_dir():
        raise BadInput(f"--out: {args.out} is a folder; give a file name (e.g. replay.rrd)")
    if args.out is not None and not args.out.parent.is_dir():
        raise BadInput(f"--out: the folder {args.out.parent} does not exist")
    t0 = time.perf_counter()
    path = _write_replay(args.run_dir, args.out)
    print(f"replay: {path} ({path.stat().st_size / 1e6:.1f} MB, written in {time.perf_counter() - t0:.1f} s)")
    if args.spawn:
        _replay("open_viewer", path)
    else:
        print(f"open it with: rerun {path}   (or vsloco replay {args.run_dir} --spawn)")
    return 0


# --------------------------------------------------------------------------- others


def _optional_module(name: str) -> ModuleType | None:
    """Import `name`, or None if that module itself does not exist (an ImportError raised
    inside an existing module is a bug and propagates)."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and (name == exc.name or name.startswith(exc.name + ".")):
            return None
        raise


def _call(module: str, function: str, **kwargs: Any) -> int:
    mod = _optional_module(module)
    fn = getattr(mod, function, None) if mod is not None else None
    if fn is None:
        return _fail(f"{module}.{function} is not available yet")
    rc = fn(**{k: v for k, v in kwargs.items() if v is not None})
    return 0 if rc is None else int(rc)


def cmd_generate(args: argparse.Namespace) -> int:
    from vsloco.formulations.native import default_cache_dir
    cache = default_cache_dir()
    blocker = next((p for p in (cache, *cache.parents) if p.exists()), None)  # the folder it goes in
    if blocker is not None and not blocker.is_dir():
        return _fail(f"the solver cache {cache} ($VSLOCO_CACHE or ~/.cache/vsloco): {blocker} is not a folder")
    return _call("vsloco.studies.verify", "generate_all")


def cmd_verify(args: argparse.Namespace) -> int:
    extra, params = None, None
    if args.run:
        from vsloco.controller.solvers import INSTANCES_NAME, load_recorded
        extra, params = {}, {}
        for run_dir in args.run:
            path = run_dir / INSTANCES_NAME
            if not path.is_file():
                return _fail(f"--run {run_dir}: no {INSTANCES_NAME} (record one with a walk run)")
            try:
                inst, par = load_recorded(path)
            except (OSError, ValueError, KeyError, TypeError) as exc:
                return _fail(f"--run {run_dir}: {INSTANCES_NAME} does not load: {exc}")
            for name, items in inst.items():
                if name in params and params[name] != par[name]:
                    return _fail(f"--run {run_dir}: {name} was solved with other parameters than in the other runs")
                params[name] = par[name]
                extra.setdefault(name, []).extend(items)
    return _call("vsloco.studies.verify", "verify_all", n_instances=args.instances,
                 extra_instances=extra, params=params)


def cmd_bench(args: argparse.Namespace) -> int:
    if _check_json_out(args.json):
        return _fail(_check_json_out(args.json))
    if getattr(args, "closed_loop", False):
        return _call("vsloco.studies.bench", "bench_closed_loop", json_path=args.json)
    if getattr(args, "sweep", False):
        return _call("vsloco.studies.sweep_bench", "bench_sweeps", json_path=args.json,
                     n_instances=args.instances)
    return _call("vsloco.studies.bench", "bench_all", json_path=args.json,
                 n_instances=args.instances)


def _check_json_out(path: Path | None) -> str | None:
    """Why the file `path` cannot be written (checked before the work whose result it holds), or None."""
    if path is None:
        return None
    if path.is_dir():
        return f"--json {path}: is a folder; give a file name"
    if not path.parent.resolve().is_dir():
        return f"--json {path}: no folder {path.parent} to write it in"
    if path.exists() and not path.is_file():
        return f"--json {path}: not a regular file"
    return None


def cmd_profile(args: argparse.Namespace) -> int:
    if _check_json_out(args.json):
        return _fail(_check_json_out(args.json))
    cfg = resolve_config(args)
    from vsloco.sim import runner
    from vsloco.sim.profile import format_profile, profile_run, write_profile
    try:
        runner.check_start_state(cfg)
    except runner.SetupError as exc:
        raise BadInput(f"config: {exc}") from None
    try:
        result = profile_run(cfg)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(format_profile(result))
    if args.json is not None:
        try:
            print(f"wrote {write_profile(result, args.json)}")
        except OSError as exc:
            return _fail(f"--json {args.json}: cannot be written ({exc.strerror or exc}); the profile is above")
    return 0


STUDY_NAMES = tuple(STUDIES)
"""Known studies, listed here so bad names fail fast."""
STUDY_FLAGS = ("n", "quick", "modes", "reference")
"""`vsloco study` flags that only some studies take."""


def _study(name: str) -> ModuleType:
    return study_module(name)


def study_listing() -> str:
    """The epilog of `vsloco study --help`: per study its one line (SUMMARY), runs by default
    (RUN_COUNT), typical time (TYPICAL_TIME) and the flags it takes (CLI_FLAGS), from each
    study's module."""
    lines = ["studies (runs by default; wall time on a 2-core machine):"]
    width = max(map(len, STUDY_NAMES))
    for name in STUDY_NAMES:
        module = _study(name)
        flags = ", ".join(f"--{f}" for f in getattr(module, "CLI_FLAGS", ()))
        lines.append(f"  {name:<{width}}  {module.SUMMARY}")
        lines.append(f"  {'':<{width}}  {module.RUN_COUNT} runs, {module.TYPICAL_TIME}"
                     + (f"; takes {flags}" if flags else ""))
    lines.append(f"example: {PROG} study paper --jobs 2 --out runs/paper")
    return "\n".join(lines)


def _study_flags(args: argparse.Namespace) -> dict[str, Any]:
    """The study-specific flags given (STUDY_FLAGS; --modes split at commas)."""
    modes = [m.strip() for m in args.modes.split(",") if m.strip()] if args.modes is not None else None
    given = {"n": args.n, "quick": args.quick or None, "modes": modes, "reference": args.reference}
    return {flag: value for flag, value in given.items() if value is not None}


def _set_value(key: str, text: str) -> Any:
    from vsloco.studies.config_io import ConfigError, parse_value
    try:
        return parse_value(text, f"--set {key}")
    except ConfigError as exc:
        raise BadInput(str(exc)) from None


def flag_overrides(flags: dict[str, tuple[str, Any]], set_keys: Collection[str]) -> dict[str, Any]:
    """{key: value} of the flags given (`flags`: flag -> (dotted key, value or None)); a flag
    whose key a --set also gives is refused (BadInput): neither silently beats the other."""
    out = {}
    for flag, (key, value) in flags.items():
        if value is None:
            continue
        if key in set_keys:
            raise BadInput(f"{flag} and --set {key}: the same key twice; give one of them")
        out[key] = value
    return out


def set_overrides(items: Sequence[str] | None, fixed_keys: Sequence[str] = ()) -> dict[str, Any]:
    """--set KEY=VALUE items as config overrides; a key in `fixed_keys` is refused (BadInput)."""
    overrides: dict[str, Any] = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise BadInput(f"--set {item!r}: expected KEY=VALUE")
        if key in fixed_keys:
            raise BadInput(f"--set {key}: the study sets it for each run")
        overrides[key] = _set_value(key, value.strip())
    return overrides


def study_config(args: argparse.Namespace, fixed_keys: Sequence[str]):
    """The base `RunConfig` of a study: defaults < --config FILE < --set < --duration/--seed."""
    from vsloco.studies.config_io import ConfigError, load_run_config

    overrides = set_overrides(args.set_, fixed_keys)
    overrides |= flag_overrides({"--duration": ("duration", args.duration), "--seed": ("seed", args.seed),
                                 "--robot": ("robot", args.robot)}, overrides)
    try:
        return load_run_config(args.config, overrides)
    except ConfigError as exc:
        raise BadInput(str(exc)) from None


def _capped_jobs(jobs: int | None, address: str | None) -> int | None:
    """--jobs, at most the CPUs this process may use (a line says so when it is capped); a
    remote Ray cluster (--address) counts its own."""
    import os
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if jobs is not None and address is None and jobs > cpus:
        print(f"--jobs {jobs}: capped at the {cpus} CPUs of this machine", file=sys.stderr)
        return cpus
    return jobs


ROBOT_SCALE_TOLERANCE = 0.1
"""-. A study whose terrains are the default robot's (it does not scale them, `SCALES_TERRAINS`)
runs another robot only if its leg length is within this fraction of the default robot's."""


def unscaled_robot(name: str, module: ModuleType, base) -> str | None:
    """The one line refusing `base`'s robot in study `name`, or None: a study that does not scale
    its terrains to the robot (the module's SCALES_TERRAINS) takes a robot of the default robot's
    size only (`ROBOT_SCALE_TOLERANCE`)."""
    if getattr(module, "SCALES_TERRAINS", False):
        return None
    from vsloco.studies.experiments.robot_scale import for_config
    scaling = for_config(base)
    if scaling is None or abs(scaling.scale - 1.0) <= ROBOT_SCALE_TOLERANCE:
        return None
    takers = [n for n in STUDY_NAMES if getattr(_study(n), "SCALES_TERRAINS", False)]
    return (f"--robot {base.robot}: the {name} study's terrains are the default robot's, and this robot's legs are "
            f"{scaling.scale:g} of its; studies that scale their terrains to the robot: {', '.join(takers)}")


def cmd_study(args: argparse.Namespace) -> int:
    if args.name not in STUDY_NAMES:
        return _fail(f"study {args.name!r}: unknown (known: {', '.join(STUDY_NAMES)})")
    if args.replay:
        _replay("rerun_module")
    from vsloco.studies.sweep import StudyInputError, SweepError, SweepOptions, check_engine, claim_study_folder
    module = _study(args.name)
    extra = _study_flags(args)
    for flag in extra:
        if flag not in getattr(module, "CLI_FLAGS", ()):
            takers = [n for n in STUDY_NAMES if flag in getattr(_study(n), "CLI_FLAGS", ())]
            return _fail(f"--{flag}: the {args.name} study does not take it (only {', '.join(takers)})")
    try:
        getattr(module, "check_cli", lambda **_: None)(**extra)
    except StudyInputError as exc:
        return _fail(str(exc))
    base = study_config(args, module.FIXED_KEYS)
    docs = _publish_target(args) if args.publish else None
    if not args.publish and (args.docs is not None or args.page is not None):
        return _fail(f"{'--docs' if args.docs is not None else '--page'}: only with --publish")
    if args.address is not None and args.engine != "ray":
        return _fail("--address: only with --engine ray")
    try:
        sweep = SweepOptions(engine=args.engine, jobs=_capped_jobs(args.jobs, args.address), address=args.address,
                             figures=args.figures, progress=not args.no_progress)
    except SweepError as exc:
        return _fail(str(exc))
    sim_runner = _optional_module("vsloco.sim.runner")
    if sim_runner is not None and hasattr(sim_runner, "check_start_state"):
        try:
            sim_runner.check_start_state(base)
        except sim_runner.SetupError as exc:
            raise BadInput(f"config: {exc}") from None
    refusal = unscaled_robot(args.name, module, base)
    if refusal:
        return _fail(refusal)
    try:
        check_engine(sweep)  # Ray missing or its address not answering: before any folder is made
    except SweepError as exc:
        return _fail(str(exc))
    out_dir = args.out if args.out is not None else default_out_dir(f"study-{args.name}")
    made = _first_missing(out_dir)  # the outermost folder this call makes, if any
    with writing_into(out_dir, f"vsloco study {args.name}", fresh=False):
        try:  # resumed only if the folder holds this study with these options
            claim_study_folder(out_dir, args.name, base, extra)
            from vsloco.studies.publish import record_session
            record_session(out_dir, getattr(args, "argv", sys.argv[1:]))
            status = _study_into(out_dir, module, base, args, sweep, extra)
        except (SweepError, StudyInputError, BadInput) as exc:
            if made is not None and not _holds_results(made):  # refused before any run: the
                shutil.rmtree(made, ignore_errors=True)        # folders it made go again
            raise BadInput(str(exc)) from None
    if status == 0 and docs is not None:
        _publish([out_dir], docs, args.page)
    return status


def _publish_target(args: argparse.Namespace) -> Path:
    """The docs folder of --publish or `vsloco report`, checked writable (BadInput)."""
    from vsloco.studies.publish import PAGE_NAME, PublishError, default_docs, results_dir
    if args.page is not None and (not PAGE_NAME.fullmatch(args.page) or args.page == "index"):
        raise BadInput(f"--page {args.page!r}: a name of a-z, 0-9, - and _ (not 'index')")
    docs = args.docs if args.docs is not None else default_docs()
    if not getattr(args, "check", False):
        try:
            results_dir(docs)
        except PublishError as exc:
            raise BadInput(str(exc)) from None
    return docs


def _publish(folders: Sequence[Path], docs: Path, page: str | None) -> None:
    from vsloco.studies.publish import PublishError, publish
    try:
        publish(folders, docs, page)
    except PublishError as exc:
        raise BadInput(str(exc)) from None
    except OSError as exc:
        raise BadInput(f"--docs {docs}: cannot write ({exc.strerror or exc})") from None


def cmd_report(args: argparse.Namespace) -> int:
    from vsloco.studies.publish import check, default_docs, restamp, results_dir
    if args.check:
        if args.folders or args.page is not None:
            return _fail("--check: takes no DIR and no --page (it reads the pages in DOCS/results/)")
        states = check(args.docs if args.docs is not None else default_docs())
        for name, state, line in states:
            print(f"{name}: {state}" + (f": {line}" if line else ""))
        if not states:
            print("no results pages")
        return 0 if all(state == "current" for _, state, _ in states) else 1
    docs = _publish_target(args)
    if args.folders:
        _publish(args.folders, docs, args.page)
    elif args.page is not None:
        return _fail("--page: only with a study folder DIR")
    else:
        for name, state, line in restamp(results_dir(docs)):
            print(f"{name}: {state}" + (f": {line}" if line else ""))
    return 0


def _first_missing(folder: Path) -> Path | None:
    """The outermost of `folder` and its parents that does not exist yet, or None."""
    missing = None
    for p in (folder, *folder.parents):
        if p.exists():
            break
        missing = p
    return missing


def _holds_results(folder: Path) -> bool:
    """A run's log or summary anywhere under `folder`."""
    from vsloco.sim.runlog import LOG_NAME, SUMMARY_NAME
    return any(p.name in (LOG_NAME, SUMMARY_NAME) for p in folder.rglob("*"))


def _study_into(out_dir: Path, module, base, args: argparse.Namespace, sweep, extra: dict) -> int:
    """The study's runs and pages, in the folder `out_dir` this process holds."""
    from vsloco.sim.processes import exit_status
    from vsloco.studies.config_io import ConfigError
    try:
        runner = getattr(module, STUDIES[args.name][1])
        runner(base, out_dir, progress=not args.no_progress, figures=not args.no_figures, log=print,
               sweep=sweep, **{k: v for k, v in extra.items() if v is not None})
    except ConfigError as exc:  # a run's own config (the study's changes to the base) is refused
        raise BadInput(str(exc)) from None
    except KeyboardInterrupt as exc:  # its workers are stopped already (the sweep's close)
        print(f"interrupted: partial study in {out_dir}", file=sys.stderr)
        return exit_status(exc)
    from vsloco.studies.publish import record_finished
    record_finished(out_dir)
    if args.replay:
        paths = write_replays(out_dir)
        print(f"replays: {len(paths)} written (replay.rrd in each run folder under {out_dir})")
    return 0


if __name__ == "__main__":
    sys.exit(console_main())
