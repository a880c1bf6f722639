"""Digests of short reference runs: the sha256 of every log channel's bytes, of the log's
schema and touchdowns, of the recorded solver calls and of the summary's deterministic fields.

The runs are deterministic (same config and seed, same log), so a refactor that keeps the
controller's arithmetic keeps every digest. `python tests/log_digests.py OUT.json` writes the
digests of the current code; `tests/test_bit_identity.py` compares against the stored ones.
"""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

RUNS = {f"{scenario}_{terrain}_{mode}": (scenario, terrain, duration, mode)
        for scenario, terrain, duration in (("stand", "flat", 1.0), ("walk", "flat", 3.0),
                                            ("walk", "steps", 3.0))
        for mode in ("high", "low", "variable")}
"""name -> (scenario, terrain, duration [s], mode): a short stand, flat and steps walk per mode."""

# Summary fields measured on the wall clock: not part of the run's result.
WALL_CLOCK = ("realtime_factor", "control_tick_median_ms")


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _array_digest(arr: np.ndarray) -> str:
    arr = np.ascontiguousarray(arr)
    return _sha(f"{arr.dtype.str}{arr.shape}".encode() + arr.tobytes())


def digest_folder(folder: Path) -> dict:
    """Digests of one run folder's log, recorded solver calls and summary."""
    out: dict = {}
    with np.load(folder / "log.npz", allow_pickle=False) as data:
        for name in sorted(data.files):
            if name == "meta":
                meta = json.loads(str(data["meta"]))
                out["meta.touchdowns"] = _sha(json.dumps(meta.get("touchdowns"), sort_keys=True).encode())
                out["meta.rows"] = meta["rows"]
            elif name == "schema":
                out["schema"] = _sha(str(data["schema"]).encode())
            else:
                out[f"log.{name}"] = _array_digest(data[name])
    for npz in ("solver_instances.npz", "solver_failed.npz"):
        if (folder / npz).exists():
            with np.load(folder / npz, allow_pickle=False) as data:
                for name in sorted(data.files):
                    out[f"{npz}.{name}"] = _array_digest(data[name])
    summary = json.loads((folder / "summary.json").read_text())
    for key in WALL_CLOCK:
        summary.pop(key, None)
    out["summary"] = _sha(json.dumps(summary, sort_keys=True).encode())
    return out


def run_and_digest(name: str, out_root: Path) -> dict:
    from vsloco.sim import runner
    from vsloco.sim.config import RunConfig
    scenario, terrain, duration, mode = RUNS[name]
    folder = out_root / name
    runner.run(RunConfig(scenario=scenario, terrain=terrain, duration=duration, mode=mode), folder,
               progress=False)
    return digest_folder(folder)


if __name__ == "__main__":
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        digests = {name: run_and_digest(name, Path(tmp)) for name in RUNS}
    Path(sys.argv[1]).write_text(json.dumps(digests, indent=1, sort_keys=True) + "\n")
