"""Registry of the formulations: name -> module, each keeping the formulation contract
(`qp_build.CONTRACT`: NAME, Params, declare, build, INPUT_NAMES, OUTPUT_NAMES, check_instance,
random_instance). A module that fails to import, or lacks part of the contract, raises (it is
not skipped silently)."""
from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

from .qp_build import contract_gaps

ORDER = ("jerk_mpc", "ik_cascade", "force_qp", "stiffness_qp")


def _load() -> dict[str, ModuleType]:
    out = {}
    for name in ORDER:
        full = f"{__package__}.{name}"
        if importlib.util.find_spec(full) is None:
            continue
        module = importlib.import_module(full)
        gaps = contract_gaps(module)
        if gaps:
            raise ImportError(f"{full}: lacks {', '.join(gaps)} of the formulation contract")
        out[name] = module
    return out


FORMULATIONS: dict[str, ModuleType] = _load()


class UnknownFormulationError(KeyError):
    """No formulation of that name (the CLI maps it to exit status 2)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "unknown formulation"


def get(name: str) -> ModuleType:
    try:
        return FORMULATIONS[name]
    except KeyError:
        raise UnknownFormulationError(
            f"formulation: unknown name {name!r} (known: {', '.join(FORMULATIONS)})") from None


def names() -> list[str]:
    return list(FORMULATIONS)
