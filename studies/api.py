"""A Python API for notebooks: load a configuration, run it, read its summary and log, run a study.

    from vsloco.studies import api

    cfg = api.load_config(scenario="walk", terrain="flat", duration=2.0, **{"sim.friction": 0.6})
    walk = api.run(cfg, "runs/walk")           # a run folder, as `vsloco sim` leaves it
    walk.summary["distance_m"]                  # summary.json
    walk.frame()["q.lf_hip_pitch"]              # the log as a DataFrame (vsloco[analysis])
    table = api.sweep("step-height", "runs/sh", quick=True)   # a study's results.csv, as a DataFrame

Thin wrappers over what the CLI uses: `config_io.load_run_config` (the file, then the overrides,
resolved by `sim.resolve`), `sim.runner.run`, each study's runner as registered in
`experiments.STUDIES`, and the sweep's results table (`sweep.results_frame`). docs/api.md has the
runnable example. Bad input raises a ValueError whose message is one line, naming the key, the
flag or the folder.
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator

from vsloco.sim.config import RunConfig

if TYPE_CHECKING:
    import pandas


@contextlib.contextmanager
def _value_errors() -> Iterator[None]:
    """The CLI's bad-input errors (`ConfigError`, `BadInput`) as ValueErrors, message kept."""
    from vsloco.studies.cli import BadInput
    from vsloco.studies.config_io import ConfigError
    try:
        yield
    except (ConfigError, BadInput) as exc:
        raise ValueError(str(exc)) from None


def load_config(path: Path | str | None = None, **overrides: Any) -> RunConfig:
    """The resolved `RunConfig`: the defaults, the TOML file `path` (if any), then `overrides`,
    by dotted key (`**{"sim.friction": 0.6}`) or by section (`sim={"friction": 0.6}`), as
    `--set` takes them. Raises ValueError (one line naming the key)."""
    from vsloco.studies.config_io import load_run_config
    with _value_errors():
        return load_run_config(path, overrides)


@dataclasses.dataclass(frozen=True)
class Run:
    """A run folder: its configuration, its summary, and its log (read when first asked for)."""

    dir: Path
    config: RunConfig
    summary: dict[str, Any]

    @classmethod
    def open(cls, run_dir: Path | str) -> "Run":
        """A run folder left by `run` or `vsloco sim` (config.toml, summary.json, log.npz)."""
        from vsloco.sim.runlog import CONFIG_NAME, SUMMARY_NAME, load_summary
        run_dir = Path(run_dir)
        return cls(run_dir, load_config(run_dir / CONFIG_NAME), load_summary(run_dir / SUMMARY_NAME))

    @functools.cached_property
    def log(self) -> dict[str, Any]:
        """The log's channels as arrays, plus "schema" and "meta" (`sim.runlog.load_log`)."""
        from vsloco.sim.runlog import LOG_NAME, load_log
        return load_log(self.dir / LOG_NAME)

    def frame(self) -> "pandas.DataFrame":
        """The log as a DataFrame, one named column per scalar (`sim.runlog.to_frame`)."""
        from vsloco.sim.runlog import to_frame
        return to_frame(self.log)


def run(cfg: RunConfig, out_dir: Path | str | None = None, progress: bool = False,
        figures: bool = False) -> Run:
    """Run `cfg` into `out_dir` (default runs/<scenario>-<time>/, as `vsloco sim`; a folder that
    holds files already is refused), with its resolved config.toml, log.npz, summary.json and,
    if `figures`, the PNG figures. A run stopped by a fall or its last safety gate returns
    normally: its summary (as summary.json holds it) says so."""
    from vsloco.sim import runner
    from vsloco.sim.runlog import CONFIG_NAME, LOG_NAME, SUMMARY_NAME, load_summary
    from vsloco.studies.cli import default_out_dir, writing_into
    from vsloco.studies.config_io import save_run_config

    out = Path(out_dir) if out_dir is not None else default_out_dir(cfg.scenario)
    with _value_errors(), writing_into(out, "vsloco.studies.api.run", fresh=True):
        cfg = save_run_config(cfg, out / CONFIG_NAME)
        runner.run(cfg, out, progress=progress)
        if figures:
            from vsloco.studies.figures import make_figures
            make_figures(out / LOG_NAME, out)
    return Run(out, cfg, load_summary(out / SUMMARY_NAME))


def studies() -> tuple[str, ...]:
    """The names `sweep` takes (`vsloco study --help` says what each does)."""
    from vsloco.studies.experiments import STUDIES
    return tuple(STUDIES)


def sweep(name: str, out_dir: Path | str, base: RunConfig | None = None, *, jobs: int | None = None,
          engine: str = "local", address: str | None = None, progress: bool = False, figures: bool = True,
          run_figures: bool = False, log: Callable[[str], None] = print, **flags: Any) -> "pandas.DataFrame":
    """Run the study `name` (`studies()`) from `base` (default: `load_config()`) into `out_dir`,
    as `vsloco study NAME` does, and return its results table (results.csv, one row per run).
    `flags`: the study's own flags (`quick=True`, `modes=["high"]`, `n=5`, `reference=DIR`:
    its CLI_FLAGS); `figures`: the study's figures; `run_figures`: each run's own. A folder
    holding a sweep already resumes it (its complete runs are kept)."""
    from vsloco.studies.experiments import STUDIES, study_module
    from vsloco.studies.sweep import SweepOptions, results_frame
    if name not in STUDIES:
        raise ValueError(f"study {name!r}: unknown (known: {', '.join(STUDIES)})")
    runner_name = STUDIES[name][1]
    module = study_module(name)
    takes = getattr(module, "CLI_FLAGS", ())
    unknown = sorted(set(flags) - set(takes))
    if unknown:
        raise ValueError(f"study {name!r}: takes no {', '.join(unknown)} (its flags: {', '.join(takes) or 'none'})")
    getattr(module, "check_cli", lambda **_: None)(**flags)
    options = SweepOptions(engine=engine, jobs=jobs, address=address, figures=run_figures, progress=progress)
    with _value_errors():  # a run's own config (the study's changes to `base`) refused
        getattr(module, runner_name)(base if base is not None else load_config(), Path(out_dir),
                                     progress=progress, figures=figures, log=log, sweep=options, **flags)
    return results_frame(out_dir)
