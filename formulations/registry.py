"""Registry of the formulations: name -> module (each with NAME, Params, declare, build,
random_instance). The motion formulations (jerk_mpc, ik_cascade) are written by another
helper to the same interface and are registered whenever their modules are present; a
present module that fails to import raises (it is not skipped silently)."""
from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

ORDER = ("jerk_mpc", "ik_cascade", "force_qp", "stiffness_qp")


def _load() -> dict[str, ModuleType]:
    out = {}
    for name in ORDER:
        full = f"{__package__}.{name}"
        if importlib.util.find_spec(full) is None:
            continue
        out[name] = importlib.import_module(full)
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
