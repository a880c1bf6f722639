"""The experiments: one module per study, each run by `vsloco study NAME` (`STUDIES`).

A study module declares, beside its own constants (with their units):
- `FIXED_KEYS`: the configuration keys it sets per run (a `--set` of one is refused);
- `SUMMARY`, `RUN_COUNT`, `TYPICAL_TIME`: its line in `vsloco study --help`;
- `PAGE`: its results page in the study folder (e.g. "comparison.md"), which
  `vsloco.studies.publish` copies into docs/results/ with its figures;
- optionally `CLI_FLAGS` (which of `vsloco study`'s --n, --quick, --modes, --reference it takes,
  passed to its runner as keyword arguments) and `check_cli(**flags)` (raises StudyInputError
  before anything runs);
- `study_configs(base)` and one runner `run_<name>(base, out_dir, progress=, figures=, log=,
  sweep=, **flags)`, which runs the sweep (`vsloco.studies.sweep.run_sweep`) and writes PAGE,
  its .json and its figures (.png) at the top of `out_dir`.

A new study: a module here, one line in `STUDIES`, a test in tests/test_<module>.py.
"""
from __future__ import annotations

import importlib
from types import ModuleType

STUDIES = {
    "paper": ("paper_study", "run_paper_study"),
    "steps-offsets": ("robustness_study", "run_steps_offsets"),
    "late-swing": ("late_swing_study", "run_late_swing"),
    "population": ("population_study", "run_population"),
    "contact-stiffness": ("contact_stiffness_study", "run_contact_stiffness"),
    "allocation": ("allocation_study", "run_allocation"),
    "tank": ("tank_study", "run_tank_study"),
    "step-height": ("step_height_study", "run_step_height"),
}
"""Study name -> (its module here, its runner); a module is imported when its study is asked for."""


def study_module(name: str) -> ModuleType:
    """The module of the study `name` (a key of STUDIES; KeyError otherwise)."""
    return importlib.import_module(f"{__name__}.{STUDIES[name][0]}")
