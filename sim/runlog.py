"""Run logging: the time-series log, summary.json, the fall check and the progress bar.

numpy only (no DART): the runner appends one row per control tick (200 Hz) and saves the log at
the end of the run, on a fall, and on Ctrl-C.

Log file schema (`log.npz` in the run folder, `numpy.load(path, allow_pickle=False)` reads it)
-------------------------------------------------------------------------------------------------
One array per channel, first axis = control ticks (N rows, t strictly increasing), float64.
Two extra entries are 0-d unicode arrays holding JSON:
- `schema`: {channel: {"shape": [...per-row shape...], "unit": str, "description": str,
             "columns": [a label per component, row-major; absent for a scalar channel or
             one whose components have no names]}};
- `meta`:   {"config": <resolved run config as a dict>, "seed": int, "versions": {...},
             "rows": N, "complete": bool, ...anything the runner adds}.
A row a channel was not given in holds NaN.

Standard channels (actuated joint index = leg * 5 + j, legs 0..3 = LF, RF, LB, RB, joints
j = 0..4 = hip yaw, hip pitch, knee pitch, ankle pitch, ankle yaw; per-leg 3-vectors at
leg * 3 + (x, y, z), world frame):

| channel  | per row | unit    | meaning                                                      |
| -------- | ------- | ------- | ------------------------------------------------------------ |
| t        | ()      | s       | simulated time at the tick                                    |
| base_pos | (3,)    | m       | pelvis origin, world frame                                    |
| base_quat| (4,)    | -       | pelvis orientation, quaternion x, y, z, w                     |
| base_rpy | (3,)    | rad     | pelvis roll, pitch, yaw (ZYX)                                 |
| q        | (20,)   | rad     | measured actuated joint positions                             |
| qd       | (20,)   | rad/s   | measured actuated joint velocities                            |
| q_des    | (20,)   | rad     | joint position references (whole-body IK, Eq. 2)              |
| qd_des   | (20,)   | rad/s   | joint velocity references                                     |
| tau_ff   | (20,)   | Nm      | feedforward torques (Eq. 8)                                   |
| tau      | (20,)   | Nm      | torques applied in the last physics step of the tick (Eq. 9)  |
| kp       | (20,)   | Nm/rad  | joint stiffness gains in use                                  |
| kd       | (20,)   | Nms/rad | joint damping gains in use                                    |
| f_des    | (12,)   | N       | desired contact forces (Eq. 6 / Eq. 18)                       |
| f_est    | (12,)   | N       | estimated contact forces (Eq. 10)                             |
| f_true   | (12,)   | N       | ground-truth contact forces (evaluation only, never fed back) |
| contact  | (4,)    | -       | contact state per leg used by the planner, 1.0 / 0.0          |
| phase    | ()      | -       | planner phase code (Figure 3)                                 |
| e_tank   | (4,)    | J       | energy in each leg's tank (Eq. 15-18d)                        |
| kc_z     | (4,)    | N/m     | achieved Cartesian z-stiffness per leg (Eq. 19)               |
| kc_z_des | (4,)    | N/m     | desired Cartesian z-stiffness per leg (Sec. 4.2.1)            |

Other channels may be added by a scenario: give their unit, description and column labels
through `info`.

Column labels come from `controller.robot_description` (`joint_labels`: lf_hip_yaw ...
rb_ankle_yaw; `leg_axis_labels`: lf.x ... rb.z; `leg_labels`: lf ... rb; `AXES`), so
`to_frame` (pandas, `pip install "vsloco[analysis]"`) names every scalar of the log:
`q.lf_hip_pitch`, `f_true.rb.z`, `feet_pos.lf.x`, `base_rpy.roll`; a channel without labels
gets `name.0`, `name.1`, ...
"""
from __future__ import annotations

import json
import math
import platform
import sys
import time
import zipfile
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, TextIO

import numpy as np

from vsloco.controller.robots import DEFAULT_ROBOT, RobotSpec, robot_spec

if TYPE_CHECKING:  # pandas is optional (vsloco[analysis]) and imported by `to_frame` only
    import pandas

LOG_NAME = "log.npz"
SUMMARY_NAME = "summary.json"
CONFIG_NAME = "config.toml"

AXES = ("x", "y", "z")
"""World-frame axes, the components of a 3-vector."""


def robot_channels(spec: RobotSpec) -> dict[str, tuple[tuple[int, ...], str, str, tuple[str, ...] | None]]:
    """The standard channels for robot `spec`: name -> (per-row shape, unit, description, column
    labels or None)."""
    joints, feet, legs = tuple(spec.joint_labels()), tuple(spec.leg_axis_labels()), tuple(spec.leg_labels())
    nj, nf, nl = len(joints), len(feet), len(legs)
    return {
        "t": ((), "s", "simulated time at the control tick", None),
        "base_pos": ((3,), "m", "base origin, world frame", AXES),
        "base_quat": ((4,), "-", "base orientation quaternion (x, y, z, w)", ("x", "y", "z", "w")),
        "base_rpy": ((3,), "rad", "base roll, pitch, yaw (ZYX)", ("roll", "pitch", "yaw")),
        "q": ((nj,), "rad", "measured actuated joint positions", joints),
        "qd": ((nj,), "rad/s", "measured actuated joint velocities", joints),
        "q_des": ((nj,), "rad", "joint position references (whole-body IK, Eq. 2)", joints),
        "qd_des": ((nj,), "rad/s", "joint velocity references", joints),
        "tau_ff": ((nj,), "Nm", "feedforward torques (Eq. 8)", joints),
        "tau": ((nj,), "Nm", "torques applied in the last physics step of the tick (Eq. 9)", joints),
        "kp": ((nj,), "Nm/rad", "joint stiffness gains in use", joints),
        "kd": ((nj,), "Nms/rad", "joint damping gains in use", joints),
        "f_des": ((nf,), "N", "desired contact forces, world frame (Eq. 6 / Eq. 18)", feet),
        "f_est": ((nf,), "N", "estimated contact forces, world frame (Eq. 10)", feet),
        "f_true": ((nf,), "N", "ground-truth contact forces (evaluation only)", feet),
        "contact": ((nl,), "-", "contact state per leg used by the planner (1 contact, 0 swing)", legs),
        "phase": ((), "-", "planner phase code (Figure 3)", None),
        "e_tank": ((nl,), "J", "tank energy per leg (Eq. 15-18d)", legs),
        "kc_z": ((nl,), "N/m", "achieved Cartesian z-stiffness per leg (Eq. 19)", legs),
        "kc_z_des": ((nl,), "N/m", "desired Cartesian z-stiffness per leg (Sec. 4.2.1)", legs),
    }


def log_spec(log_or_meta) -> RobotSpec:
    """The robot of a log (its meta's `robot`; a log written before robots were an input is the
    default robot's)."""
    meta = getattr(log_or_meta, "meta", log_or_meta)
    if isinstance(meta, Mapping) and isinstance(meta.get("meta"), Mapping):  # a loaded log (`load_log`)
        meta = meta["meta"]
    name = meta.get("robot") if isinstance(meta, Mapping) else None
    return robot_spec(str(name) if name else DEFAULT_ROBOT)


def leg_names(log_or_meta) -> tuple[str, ...]:
    """The legs of a log's robot (figure labels)."""
    return log_spec(log_or_meta).legs


def joint_names_in_leg(log_or_meta) -> tuple[str, ...]:
    """The joints of a leg of a log's robot as figure labels (hip yaw, hip pitch, ...)."""
    return tuple(joint.replace("_", " ") for joint in log_spec(log_or_meta).leg_joints)


STANDARD_CHANNELS = robot_channels(robot_spec())
"""The standard channels for the default robot (`robot_channels`); a log of another robot keeps
its own in its schema."""
LEGS = robot_spec().legs
"""The default robot's legs (figures read a log's own: `leg_names`)."""
JOINTS = joint_names_in_leg({})
"""The default robot's joints of a leg as figure labels (figures read a log's own:
`joint_names_in_leg`)."""
N_JOINTS = len(LEGS) * len(JOINTS)

# The channels every closed-loop run logs (stand and walk); add e_tank etc. for variable mode.
BASIC_CHANNELS = ("t", "base_pos", "base_quat", "base_rpy", "q", "qd", "q_des", "qd_des",
                  "tau_ff", "tau", "kp", "kd", "f_des", "f_est", "f_true", "contact", "phase")

# summary.json: these keys first, in this order; the rest sorted after them.
SUMMARY_KEYS = ("robot", "scenario", "mode", "terrain", "duration_s", "sim_dt", "fell", "fall_reason",
                "base_final_xyz", "base_max_drift_m", "realtime_factor", "control_tick_median_ms")


def standard_channels(*names: str, spec: RobotSpec | None = None) -> dict[str, tuple[int, ...]]:
    """Per-row shapes of standard channels, e.g. `RunLog(standard_channels(*BASIC_CHANNELS), n)`
    (of robot `spec`; default the default robot)."""
    table = STANDARD_CHANNELS if spec is None else robot_channels(spec)
    return {name: table[name][0] for name in names}


class RunLog:
    """Preallocated per-channel arrays filled one row per control tick.

    `channels` maps a channel name to its per-row shape (() for a scalar). `capacity` is the
    expected number of rows; the log grows (doubling) if a run writes more.
    `info` gives (unit, description) or (unit, description, column labels) for channels
    that are not standard (labels: one per component, row-major; None or absent: unnamed).
    """

    def __init__(self, channels: Mapping[str, tuple[int, ...]], capacity: int,
                 meta: Mapping[str, Any] | None = None,
                 info: Mapping[str, tuple[str, str]] | None = None) -> None:
        if "t" not in channels:
            raise ValueError("RunLog: a log needs the time channel 't'")
        self.shapes = {name: tuple(int(d) for d in shape) for name, shape in channels.items()}
        self.schema = {name: channel_schema(name, shape, info) for name, shape in self.shapes.items()}
        self.meta: dict[str, Any] = dict(meta or {})
        self._capacity = max(int(capacity), 1)
        self._arrays = {name: np.full((self._capacity, *shape), np.nan)
                        for name, shape in self.shapes.items()}
        self.rows = 0

    def append(self, **values: Any) -> None:
        """Write one row; channels not given stay NaN. Values are anything numpy can assign."""
        n = self.rows
        if n == self._capacity:
            self._grow()
        arrays = self._arrays
        try:
            for name, value in values.items():
                arrays[name][n] = value
        except KeyError as exc:
            raise KeyError(f"RunLog.append: unknown channel {exc.args[0]!r}") from None
        self.rows = n + 1

    def _grow(self) -> None:
        new_capacity = 2 * self._capacity
        for name, arr in self._arrays.items():
            bigger = np.full((new_capacity, *arr.shape[1:]), np.nan)
            bigger[: self._capacity] = arr
            self._arrays[name] = bigger
        self._capacity = new_capacity

    def __len__(self) -> int:
        return self.rows

    def __getitem__(self, name: str) -> np.ndarray:
        """The rows written so far of one channel (a view)."""
        return self._arrays[name][: self.rows]

    def save(self, path: Path | str, complete: bool = True, **meta: Any) -> Path:
        """Write the rows so far to `path` (.npz); `complete=False` marks a partial log (fall
        stops are complete: the run ended as designed). The file is written to a temporary
        name of this process and renamed, so an interrupted save never leaves a truncated log."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        full_meta = {**self.meta, **meta, "rows": self.rows, "complete": bool(complete)}
        full_meta.setdefault("versions", versions())
        entries = {name: arr[: self.rows] for name, arr in self._arrays.items()}
        entries["schema"] = np.array(json.dumps(self.schema, sort_keys=True))
        entries["meta"] = np.array(json.dumps(jsonable(full_meta), sort_keys=True))
        from vsloco.sim.folders import atomic_file
        with atomic_file(path) as fh:
            np.savez_compressed(fh, **entries)
        return path


def channel_schema(name: str, shape: tuple[int, ...],
                   info: Mapping[str, tuple] | None = None) -> dict[str, Any]:
    """One channel's schema entry (module doc) from `info` (unit, description[, labels]), else
    STANDARD_CHANNELS; labels that do not fit the shape are a ValueError."""
    if info and name in info:
        unit, description, *rest = info[name]
        columns = rest[0] if rest else None
    elif name in STANDARD_CHANNELS:
        _, unit, description, columns = STANDARD_CHANNELS[name]
    else:
        unit, description, columns = "?", "", None
    entry: dict[str, Any] = {"shape": list(shape), "unit": unit, "description": description}
    if columns is not None and shape:
        if len(columns) != math.prod(shape) or len(set(columns)) != len(columns):
            raise ValueError(f"RunLog: channel {name!r}: {len(columns)} column labels for shape {shape}, "
                             f"need {math.prod(shape)} distinct ones")
        entry["columns"] = [str(c) for c in columns]
    return entry


class DamagedFileError(ValueError):
    """A run folder's file that is not what it should be (truncated, random bytes, another
    file's contents); the message is one line naming the file."""


def npz_reason(exc: BaseException) -> str:
    """A short reason why numpy could not load an archive (random bytes read as a pickle)."""
    text = " ".join(str(exc).split())
    return "not an npz archive" if "pickle" in text and "Object arrays" not in text else (text[:100] or type(exc).__name__)


def load_log(path: Path | str) -> dict[str, Any]:
    """The log's channels as arrays, plus "schema" and "meta" as parsed dicts. A file that is
    not a run log is a DamagedFileError naming it (a missing one, FileNotFoundError)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            if not hasattr(data, "files"):
                raise ValueError("one array, not an archive of channels")
            out: dict[str, Any] = {name: data[name] for name in data.files
                                   if name not in ("schema", "meta")}
            out["schema"] = json.loads(str(data["schema"])) if "schema" in data.files else {}
            out["meta"] = json.loads(str(data["meta"])) if "meta" in data.files else {}
    except FileNotFoundError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        # object arrays (no pickles are loaded), truncated or random bytes, a broken member
        raise DamagedFileError(f"{path}: not a readable run log ({npz_reason(exc)})") from None
    if not (isinstance(out["schema"], dict) and isinstance(out["meta"], dict)):
        raise DamagedFileError(f"{path}: not a run log (its schema or meta is not a table)")
    t = out.get("t")
    if t is None or t.ndim != 1 or not np.issubdtype(t.dtype, np.number):
        raise DamagedFileError(f"{path}: not a run log (no time channel t)")
    return out


def column_names(name: str, entry: Mapping[str, Any]) -> list[str]:
    """The frame columns of one channel from its schema entry: `name` for a scalar, else
    `name.<label>` per component (its "columns"; `name.0`, `name.1`, ... without them, `name.i.j`
    for a 2-D row)."""
    shape = tuple(entry.get("shape") or ())
    if not shape:
        return [name]
    labels = entry.get("columns") or [".".join(map(str, ix)) for ix in np.ndindex(*shape)]
    return [f"{name}.{label}" for label in labels]


def to_frame(source: "Path | str | Mapping[str, Any] | RunLog") -> "pandas.DataFrame":
    """A run log as a pandas DataFrame (`pip install "vsloco[analysis]"`), one row per control
    tick and one named column per scalar (`column_names`), `t` first. `source`: a log file, a
    run folder holding one, what `load_log` returned, or a RunLog. `frame.attrs` holds "units"
    ({column: unit}) and "meta" (the log's meta, when read from a file)."""
    try:
        import pandas as pd
    except ModuleNotFoundError:
        raise ModuleNotFoundError('vsloco.sim.runlog.to_frame needs pandas: pip install "vsloco[analysis]"') from None
    if isinstance(source, RunLog):
        schema, meta, arrays = source.schema, dict(source.meta), {name: source[name] for name in source.shapes}
    else:
        data = source if isinstance(source, Mapping) else load_log(_log_path(Path(source)))
        schema, meta = data["schema"], data["meta"]
        arrays = {name: value for name, value in data.items() if name not in ("schema", "meta")}
    names = ["t"] + [name for name in arrays if name != "t"]
    rows = len(arrays["t"])
    columns, blocks, units = [], [], {}
    for name in names:
        entry = schema.get(name) or {"shape": list(arrays[name].shape[1:])}
        cols = column_names(name, entry)
        columns += cols
        blocks.append(np.asarray(arrays[name], dtype=float).reshape(rows, len(cols)))
        units.update(dict.fromkeys(cols, entry.get("unit", "?")))
    frame = pd.DataFrame(np.hstack(blocks) if blocks else np.empty((rows, 0)), columns=columns)
    frame.attrs.update(units=units, meta=meta)
    return frame


def _log_path(path: Path) -> Path:
    """The log file of `path`: the file itself, or a run folder's LOG_NAME."""
    return path / LOG_NAME if path.is_dir() else path


def load_summary(path: Path | str) -> dict[str, Any]:
    """A run's summary.json as a dict; DamagedFileError naming the file if it is not a JSON
    object (FileNotFoundError if it is missing)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise
    except (OSError, ValueError) as exc:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        raise DamagedFileError(f"{path}: not a readable summary ({' '.join(str(exc).split())[:120]})") from None
    if not isinstance(data, dict):
        raise DamagedFileError(f"{path}: not a run summary (a JSON {type(data).__name__}, not an object)")
    return data


def versions() -> dict[str, str]:
    """Versions of what shaped the run; modules are reported only if already imported."""
    out = {"python": platform.python_version(), "numpy": np.__version__}
    try:
        from importlib.metadata import version
        out["vsloco"] = version("vsloco")
    except Exception:  # not installed as a distribution: the log still saves
        out["vsloco"] = "unknown"
    for module in ("dartpy", "pinocchio", "casadi"):
        mod = sys.modules.get(module)
        if mod is not None:
            out[module] = str(getattr(mod, "__version__", "unknown"))
    return out


# --------------------------------------------------------------------------- summary.json


def jsonable(value: Any) -> Any:
    """`value` in JSON types: numpy arrays and scalars, tuples, paths and keys converted; NaN and inf become None."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None  # JSON has no NaN / inf
    if isinstance(value, Path):
        return str(value)
    return value


def write_summary(path: Path | str, summary: Mapping[str, Any]) -> Path:
    """Write `summary` as JSON: numpy types converted, NaN/inf as null, SUMMARY_KEYS first in
    their documented order, then the other keys sorted."""
    path = Path(path)
    ordered = {k: summary[k] for k in SUMMARY_KEYS if k in summary}
    ordered.update({k: summary[k] for k in sorted(summary) if k not in ordered})
    from vsloco.sim.folders import write_atomic
    return write_atomic(path, json.dumps(jsonable(ordered), indent=2) + "\n")


# --------------------------------------------------------------------------- fall check


def fall_check(base_height_above_ground: float, rpy, fall_height: float,
               fall_tilt_deg: float) -> tuple[bool, str]:
    """(fell, reason): base lower than `fall_height` above the ground under it, or base z axis
    tilted more than `fall_tilt_deg` from vertical. `rpy` is ZYX roll, pitch, yaw;
    the tilt is acos(cos(roll) cos(pitch)), independent of yaw. Reason is "" when standing."""
    if not base_height_above_ground >= fall_height:  # NaN counts as a fall
        return True, (f"base height {base_height_above_ground:.3f} m below "
                      f"{fall_height:.3f} m")
    roll, pitch = float(rpy[0]), float(rpy[1])
    cos_tilt = max(-1.0, min(1.0, math.cos(roll) * math.cos(pitch)))
    tilt_deg = math.degrees(math.acos(cos_tilt))
    if not tilt_deg <= fall_tilt_deg:
        return True, f"base tilt {tilt_deg:.1f} deg over {fall_tilt_deg:.1f} deg"
    return False, ""


# --------------------------------------------------------------------------- progress bar


class Progress:
    """Progress bar on stderr in simulated time: `update(t)` each tick, `close()` at the end.

    On a terminal it redraws one line with '\\r' at most `max_hz` times a second; otherwise it
    prints a line every `line_interval_s` seconds of wall time. Silent when not enabled."""

    def __init__(self, total_s: float, enabled: bool = True, stream: TextIO | None = None,
                 max_hz: float = 5.0, line_interval_s: float = 10.0, width: int = 30) -> None:
        self.total_s = float(total_s)
        self.enabled = bool(enabled)
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.width = width
        self._period = 1.0 / max_hz if self.tty else line_interval_s
        self._start = time.perf_counter()
        self._next = self._start + self._period
        self._last_t = 0.0

    def update(self, sim_t: float) -> None:
        if not self.enabled:
            return
        self._last_t = sim_t
        now = time.perf_counter()
        if now < self._next:
            return
        self._next = now + self._period
        self._draw(sim_t, now)

    def line(self, sim_t: float, now: float | None = None) -> str:
        now = time.perf_counter() if now is None else now
        frac = min(max(sim_t / self.total_s, 0.0), 1.0) if self.total_s > 0 else 1.0
        wall = now - self._start
        rtf = sim_t / wall if wall > 0 else float("inf")
        filled = int(round(frac * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        return (f"[{bar}] {sim_t:7.2f}/{self.total_s:.2f} s {100 * frac:5.1f}%  "
                f"real-time factor {rtf:5.2f}x")

    def _draw(self, sim_t: float, now: float) -> None:
        text = self.line(sim_t, now)
        if self.tty:
            self.stream.write("\r" + text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self, sim_t: float | None = None) -> None:
        """Draw the final state (at `sim_t` if given, else the last update) and end the line."""
        if not self.enabled:
            return
        self._draw(self._last_t if sim_t is None else sim_t, time.perf_counter())
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
        self.enabled = False

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
