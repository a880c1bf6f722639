"""The controller's solvers: generated C where available, interpreted CasADi otherwise (said once).

Each solver is a callable taking the formulation's named inputs as keyword arguments and
returning a dict of numpy arrays by output name.
"""
from __future__ import annotations

import importlib
import warnings
from collections.abc import Mapping

import numpy as np

from vsloco.formulations.runtime import FastCall

_sum = np.add.reduce


class Outputs(Mapping):
    """A solve's outputs by name, read lazily from the solver's buffers: each access returns a
    fresh 2-D copy (as ``DM.full()`` would), so a result kept by the caller never changes when
    the solver runs again. Reading only what is needed keeps the 200 Hz loop cheap."""

    def __init__(self, fast: FastCall) -> None:
        self._fast = fast
        self._names = fast.output_names
        f = fast.fun
        self._shape = {name: (f.size1_out(i), f.size2_out(i)) for i, name in enumerate(f.name_out())}
        self._raw = fast._out  # every output's nonzeros, as the solver wrote them
        # Dense outputs are copied straight from their buffers (the solver's own arrays).
        self._dense = {name: fast._out[name] for i, name in enumerate(f.name_out())
                       if f.sparsity_out(i).nnz() == f.sparsity_out(i).numel()}

    def __getitem__(self, name: str) -> np.ndarray:
        raw = self._dense.get(name)
        if raw is not None:
            return raw.copy().reshape(self._shape[name], order="F")  # the layout the general path gives
        return np.array(self._fast.out(name), dtype=float).reshape(self._shape[name], order="F")

    def all_finite(self, names) -> bool:
        """Whether the named outputs are all finite, read in place (their nonzeros: a sparse
        output's structural zeros are finite)."""
        for n in names:
            raw = self._raw[n]
            total = float(_sum(raw))  # finite, so is every term; an overflow checks one by one
            if not (total - total == 0.0 or np.isfinite(raw).all()):
                return False
        return True

    def flag(self, name: str) -> float:
        """The first entry of output `name` (a flag such as ``success``), without a copy."""
        return float(self._raw[name][0])

    def __contains__(self, name) -> bool:  # Mapping's would copy the output to test for it
        return name in self._shape

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


class NamedCall:
    """Call a casadi Function by input name; outputs as numpy arrays by name.

    The call goes through preallocated buffers (`vsloco.formulations.runtime.FastCall`): about
    45 us instead of 300 us for the stiffness-and-force QP, whose plain keyword call mostly
    converts its twenty outputs.

    With `record_every` > 0 it keeps a copy of the inputs of every n-th successful call (at
    most `record_max`), so offline verification can re-solve the problems whose solutions the
    controller used in closed loop (a failed call's output never reaches the robot: it is
    replaced by a fallback or the previous plan, and counted by the caller). The inputs of the first
    `record_max` unsuccessful calls are kept too (`failed`), for offline study.
    """

    def __init__(self, fun, kind: str, params=None, record_every: int = 0, record_max: int = 50) -> None:
        self.fun = fun
        self.kind = kind
        self.name = fun.name()
        self.params = params
        self.record_every = record_every
        self.record_max = record_max
        self.recorded: list[dict[str, np.ndarray]] = []
        self.failed: list[dict[str, np.ndarray]] = []
        self._calls = 0
        self._fast = FastCall(fun, kind)
        self._outputs = Outputs(self._fast)

    def __call__(self, **inputs) -> Outputs | None:
        """Outputs by name (valid until the next call), or None when the evaluation reported
        an error (ill-posed data, solver error): the caller falls back and counts it; nothing
        from a failed call reaches the joints."""
        fast = self._fast
        for k, v in inputs.items():
            fast.set(k, v)
        try:
            ok = fast.evaluate() == 0
        except RuntimeError:  # an interpreted solver with error_on_fail, ill-posed data
            ok = False
        out = self._outputs if ok else None
        if solved(out):
            if self.record_every:
                if self._calls % self.record_every == 0 and len(self.recorded) < self.record_max:
                    self.recorded.append(_copy_inputs(inputs))
                self._calls += 1
        elif len(self.failed) < self.record_max:
            self.failed.append(_copy_inputs(inputs))
        return out


def _copy_inputs(inputs: dict) -> dict[str, np.ndarray]:
    return {k: np.array(v, dtype=float) for k, v in inputs.items()}


def solved(out: dict | None, *names: str) -> bool:
    """The call returned, reported success, and the named outputs are finite."""
    if out is None:
        return False
    if isinstance(out, Outputs):
        return not ("success" in out and not out.flag("success") > 0.5) and out.all_finite(names)
    if "success" in out and not float(np.ravel(out["success"])[0]) > 0.5:
        return False
    for n in names:
        if not np.isfinite(out[n]).all():
            return False
    return True


def load_solver(name: str, params=None, generated: bool = True, record_every: int = 0) -> NamedCall:
    module = importlib.import_module(f"vsloco.formulations.{name}")
    params = params if params is not None else module.Params()
    if generated:
        from vsloco.formulations import codegen
        fun, kind = codegen.get_solver(module, params)  # says so itself if it falls back
        return NamedCall(fun, kind, params, record_every)
    warnings.warn(f"{name}: using the interpreted CasADi Function (generated code not requested)", stacklevel=2)
    return NamedCall(module.build(params), "interpreted", params, record_every)


def load_solvers(params_by_name: dict, generated: bool = True, record_every: dict | None = None) -> dict[str, NamedCall]:
    """`record_every` maps a formulation to its recording period in calls (none: no recording)."""
    every = record_every or {}
    return {name: load_solver(name, p, generated, every.get(name, 0)) for name, p in params_by_name.items()}


# -- recorded instances (for `vsloco verify --run DIR`) -----------------------------------------
INSTANCES_NAME = "solver_instances.npz"


FAILED_NAME = "solver_failures.npz"


def save_recorded(path, solvers: dict[str, NamedCall], which: str = "recorded") -> None:
    """One npz: '<formulation>/<input>' stacked over the recorded calls, and
    '<formulation>/params' the Params they were solved with (JSON). `which` is "recorded" (the
    successful calls kept for verification) or "failed" (the failed calls)."""
    import dataclasses
    import json
    entries = {}
    for name, s in solvers.items():
        calls = getattr(s, which)
        if not calls:
            continue
        for key in calls[0]:
            entries[f"{name}/{key}"] = np.stack([r[key] for r in calls])
        entries[f"{name}/params"] = np.array(json.dumps(dataclasses.asdict(s.params)))
    if entries:  # to a temporary name, renamed: an interrupted write leaves no truncated file
        import os
        from pathlib import Path
        tmp = Path(path).with_name(f".{Path(path).name}.{os.getpid()}.tmp")  # one per process
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **entries)
        os.replace(tmp, path)


def load_recorded(path) -> tuple[dict[str, list[dict]], dict]:
    """(instances by formulation, Params by formulation) from a `save_recorded` file; ValueError
    (one line) for a file that is not one (truncated, random bytes, another archive)."""
    import zipfile
    import zlib
    try:
        with np.load(path, allow_pickle=False) as data:
            return _recorded(data)
    except FileNotFoundError:
        raise
    except (OSError, ValueError, EOFError, KeyError, IndexError, TypeError, zipfile.BadZipFile,
            zlib.error) as exc:
        text = " ".join(str(exc).split())  # numpy reads random bytes as a pickle
        reason = "not an npz archive" if "pickle" in text and "Object arrays" not in text else text[:100]
        raise ValueError(f"not a recording of solver instances ({reason})") from None


def _recorded(data) -> tuple[dict[str, list[dict]], dict]:
    import dataclasses
    import json
    from vsloco.formulations import registry
    if not hasattr(data, "files"):
        raise ValueError("one array, not an archive")
    instances: dict[str, list[dict]] = {}
    params: dict = {}
    names = sorted({k.split("/")[0] for k in data.files})
    for name in names:
        if name not in registry.names() or f"{name}/params" not in data.files:
            raise ValueError(f"{name!r} is not a formulation's recording")
        module = importlib.import_module(f"vsloco.formulations.{name}")
        raw = json.loads(str(data[f"{name}/params"]))
        kinds = {f.name: type(f.default) for f in dataclasses.fields(module.Params)}
        params[name] = module.Params(**{k: tuple(v) if kinds.get(k) is tuple else v for k, v in raw.items()})
        keys = [k.split("/", 1)[1] for k in data.files if k.startswith(name + "/") and not k.endswith("/params")]
        n = len(data[f"{name}/{keys[0]}"])
        instances[name] = [{k: data[f"{name}/{k}"][i] for k in keys} for i in range(n)]
    return instances, params
