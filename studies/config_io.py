"""Reading and writing the run configuration tree (`vsloco.sim.config.RunConfig`) as TOML.

The loader is generic over nested frozen dataclasses: it walks `dataclasses.fields` and their
resolved type hints, so a sub-tree added to `RunConfig` later (formulation parameters, planner,
MPC) is read and written with no change here.

Rules:
- a key that is not a field is an error naming its dotted path;
- values are type-checked against the field's annotation: ints are accepted for floats, lists for
  tuples (of the annotated length), but a bool is never an int or a float and an int is never a
  bool;
- validation in the dataclasses' `__post_init__` (ValueError) surfaces with its message;
- a missing file or a TOML syntax error is one line naming the file.
Every failure is a `ConfigError` whose message is a single line.

`config_to_dict` and `dump_toml` write the resolved tree back, so that
`vsloco sim --config runs/X/config.toml` repeats run X.
"""
from __future__ import annotations

import dataclasses
import enum
import math
import re
import types
import typing
from pathlib import Path
from typing import Any, Mapping

from vsloco.sim.config import RunConfig
from vsloco.sim.input_files import InputFileError, parse_toml, read_toml


class ConfigError(Exception):
    """Bad configuration input; the message is one line naming the key or the file."""


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


# --------------------------------------------------------------------------- reading


def load_config(path: Path | str | None, overrides: Mapping[str, Any] | None = None,
                cls: type = RunConfig) -> RunConfig:
    """The `RunConfig` of the defaults, updated by the TOML file `path` (if any), then by
    `overrides` (command-line flags; they win over the file).

    `overrides` maps dotted keys ("controller.gains.kp_high") or nested dicts to values;
    a value of None means "not given" and is skipped.
    """
    data, origin = _raw(path, overrides)
    return _build(cls, data, "", origin)


def load_run_config(path: Path | str | None, overrides: Mapping[str, Any] | None = None) -> RunConfig:
    """`load_config`, then `vsloco.sim.resolve.resolve` with the keys the file and the
    overrides set (a derived key set to another value than it resolves to is refused): the
    config that runs, as it is saved. Every failure is a one-line ConfigError."""
    from vsloco.sim.resolve import resolve
    data, origin = _raw(path, overrides)
    cfg = _build(RunConfig, data, "", origin)
    try:  # a robot file's values of derived keys are the sizes they are checked with, then derived
        return resolve(cfg, given=set(_leaf_keys(data, "")) - origin.robot_keys)
    except ValueError as exc:
        raise ConfigError(f"config: {_one_line(exc)}{origin.any()}") from None


def _raw(path: Path | str | None, overrides: Mapping[str, Any] | None) -> tuple[dict[str, Any], "_Origin"]:
    """The robot file's config table, under the file's tables with the overrides merged in, and
    where each value came from."""
    data: dict[str, Any] = _read_toml(Path(path)) if path is not None else {}
    cli_keys: set[str] = set()
    for key, value in (overrides or {}).items():
        if value is not None:
            _merge_dotted(data, key, value, cli_keys)
    robot_keys: set[str] = set()
    robot = data.get("robot", RunConfig.robot)
    if isinstance(robot, str):  # a wrong type is reported by the build, with the key
        from vsloco.controller.robots import RobotFileError, robot_spec
        try:
            spec = robot_spec(robot)
        except RobotFileError as exc:
            raise ConfigError(f"config: {exc}") from None
        robot_keys = set(_leaf_keys(spec.config, "")) - set(_leaf_keys(data, ""))
        data = _under(spec.config, data)
    return data, _Origin(None if path is None else str(path), cli_keys, robot_keys, robot)


def _under(base: Mapping[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    """`top` merged over a copy of `base`, table by table."""
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _under(out[key], value)
        else:
            out[key] = value
    return out


def _leaf_keys(data: Mapping[str, Any], prefix: str):
    for key, value in data.items():
        if isinstance(value, Mapping):
            yield from _leaf_keys(value, _join(prefix, key))
        else:
            yield _join(prefix, key)


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        return read_toml(path, "config")
    except InputFileError as exc:
        raise ConfigError(str(exc)) from None


def parse_value(text: str, where: str) -> Any:
    """A --set value read as TOML (bounded as a file is: `sim.input_files`), else as text."""
    try:
        return parse_toml(f"v = {text}", where)["v"]
    except InputFileError as exc:
        if "not valid TOML" in str(exc):
            return text
        raise ConfigError(str(exc)) from None


def _merge_dotted(data: dict, key: str, value: Any, cli_keys: set[str]) -> None:
    if isinstance(value, Mapping):
        for sub, sub_value in value.items():
            _merge_dotted(data, f"{key}.{sub}", sub_value, cli_keys)
        return
    parts = key.split(".")
    node = data
    for i, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"config: {'.'.join(parts[:i + 1])}: is a value, not a table "
                              f"(override {key!r})")
        node = child
    node[parts[-1]] = value
    cli_keys.add(key)


@dataclasses.dataclass(frozen=True)
class _Origin:
    """Where the raw values came from, for error messages."""

    file: str | None
    cli_keys: set[str]
    robot_keys: set[str] = dataclasses.field(default_factory=set)
    robot: str = ""

    def of(self, key: str) -> str:
        if key in self.cli_keys:
            return " (command line)"
        if key in self.robot_keys:
            return f" (robot file {self.robot}.toml)"
        return f" in {self.file}" if self.file else ""

    def any(self) -> str:
        return f" (config {self.file})" if self.file else ""


def _build(cls: type, data: Any, prefix: str, origin: _Origin):
    from vsloco.sim.resolve import range_problem, type_hints
    if not isinstance(data, Mapping):
        raise ConfigError(f"config: {prefix}: expected a table, got {_describe(data)}{origin.of(prefix)}")
    hints = type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            dotted = _join(prefix, key)
            raise ConfigError(f"config: unknown key {dotted!r}{origin.of(dotted)}")
    kwargs = {}
    for name, value in data.items():
        dotted = _join(prefix, name)
        tp = hints[name]
        sub = _dataclass_of(tp)
        item = _dataclass_items_of(tp)
        if sub is not None:
            kwargs[name] = _build(sub, value, dotted, origin)
        elif item is not None:  # an array of tables, [[sim.pushes]]
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f"config: {dotted}: expected a list of tables, got {_describe(value)}"
                                  f"{origin.of(dotted)}")
            kwargs[name] = tuple(_build(item, v, f"{dotted}[{i}]", origin) for i, v in enumerate(value))
        else:
            kwargs[name] = _coerce(value, tp, dotted, origin)
            # the field's range first: its own checks may compute with it (sim.resolve)
            problem = range_problem(cls, name, kwargs[name], dotted)
            if problem:
                raise ConfigError(f"config: {problem}{origin.of(dotted)}")
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ConfigError(f"config: {_qualify(str(exc), prefix, fields)}{origin.any()}") from None


def _qualify(message: str, prefix: str, fields: Mapping[str, Any]) -> str:
    """Give a validation message the full dotted key: a dataclass knows only its own name
    (`gains.kp_high`), the tree knows where it sits (`controller.gains.kp_high`)."""
    message = _one_line(message)
    head, sep, rest = message.partition(":")
    if sep and re.fullmatch(r"[A-Za-z_][\w.]*", head):
        leaf = head.rsplit(".", 1)[-1]
        if leaf in fields:
            return f"{_join(prefix, leaf)}:{rest}"
    return message


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def _dataclass_of(tp: Any) -> type | None:
    """The dataclass a field holds: `Params` or an optional `Params | None`."""
    if _is_dataclass_type(tp):
        return tp
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        classes = [a for a in typing.get_args(tp) if _is_dataclass_type(a)]
        if len(classes) == 1:
            return classes[0]
    return None


def _dataclass_items_of(tp: Any) -> type | None:
    """The dataclass of a `tuple[Params, ...]` field (an array of TOML tables), or None."""
    args = typing.get_args(tp)
    if typing.get_origin(tp) is tuple and len(args) == 2 and args[1] is Ellipsis and _is_dataclass_type(args[0]):
        return args[0]
    return None


_KINDS = ((bool, "booleans"), (int, "integers"), (float, "floats"), (str, "strings"), (Mapping, "tables"),
          ((list, tuple), "lists"))


def _kind(value: Any) -> str:
    return next((name for tp, name in _KINDS if isinstance(value, tp)), type(value).__name__)


def _describe(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        kinds = sorted({_kind(v) for v in value})
        return f"a list of {len(value)} {kinds[0][:-1] if len(value) == 1 else kinds[0]}" if len(kinds) == 1 else (
            f"a list of {len(value)} ({', '.join(kinds)})" if kinds else "an empty list")
    if isinstance(value, Mapping):
        return "a table"
    return f"{type(value).__name__} {value!r}"


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}s"
        if len(set(args)) == 1:
            return f"a list of {len(args)} {_type_name(args[0])}s"
        return f"a list [{', '.join(_type_name(a) for a in args)}]"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in args)
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if tp is type(None):
        return "none"
    return getattr(tp, "__name__", str(tp))


class _Mismatch(Exception):
    pass


def _coerce(value: Any, tp: Any, key: str, origin: _Origin) -> Any:
    try:
        return _convert(value, tp)
    except _Mismatch:
        raise ConfigError(f"config: {key}: expected {_type_name(tp)}, got {_describe(value)}"
                          f"{origin.of(key)}") from None


def _convert(value: Any, tp: Any) -> Any:
    if tp is Any:
        return value
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        for arg in args:
            try:
                return _convert(value, arg)
            except _Mismatch:
                pass
        raise _Mismatch
    if origin is typing.Literal:
        if value in args and type(value) in {type(a) for a in args}:
            return value
        raise _Mismatch
    if origin is tuple or tp is tuple:
        if not isinstance(value, (list, tuple)):
            raise _Mismatch
        if not args:
            return tuple(value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0]) for v in value)
        if len(value) != len(args):
            raise _Mismatch
        return tuple(_convert(v, a) for v, a in zip(value, args))
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise _Mismatch
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _Mismatch
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise _Mismatch
    if tp is str:
        if isinstance(value, str):
            return value
        raise _Mismatch
    if tp is type(None):
        if value is None:
            return None
        raise _Mismatch
    if isinstance(tp, type) and issubclass(tp, Path):
        if isinstance(value, (str, Path)):
            return Path(value)
        raise _Mismatch
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            raise _Mismatch from None
    raise TypeError(f"config_io: unsupported field type {tp!r}")


# --------------------------------------------------------------------------- writing


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """The tree as nested dicts of TOML-ready values (tuples as lists, paths as strings);
    fields that are None are left out (TOML has no null; the default applies on reading)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if value is None:
            continue
        out[f.name] = _plain(value)
    return out


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return config_to_dict(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, enum.Enum):
        return value.value
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        return value.item()
    return value


def dump_toml(data: Mapping[str, Any]) -> str:
    """TOML text for nested dicts of str, int, float, bool and lists of them
    (scalars of a table first, then its sub-tables as [a.b] headers; dicts inside lists as
    inline tables)."""
    lines: list[str] = []
    _dump_table(data, [], lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def save_config(cfg: Any, path: Path | str) -> Path:
    """Write `cfg` as TOML to `path` (read back by `load_config`)."""
    path = Path(path)
    path.write_text("# vsloco run configuration (resolved; `vsloco sim --config` this file)\n"
                    + dump_toml(config_to_dict(cfg)), encoding="utf-8")
    return path


def save_run_config(cfg: RunConfig, path: Path | str) -> RunConfig:
    """Resolve `cfg` (`vsloco.sim.resolve`; ConfigError on a bad value) and save the resolved
    tree to `path`: the file says exactly what runs. Returns the resolved config."""
    from vsloco.sim.resolve import resolve
    try:
        cfg = resolve(cfg)
    except ValueError as exc:
        raise ConfigError(f"config: {_one_line(exc)}") from None
    save_config(cfg, path)
    return cfg


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _key(name: str) -> str:
    return name if _BARE_KEY.fullmatch(name) else _toml_str(name)


def _dump_table(table: Mapping[str, Any], path: list[str], lines: list[str]) -> None:
    scalars = [(k, v) for k, v in table.items() if not isinstance(v, Mapping)]
    tables = [(k, v) for k, v in table.items() if isinstance(v, Mapping)]
    if path and (scalars or not tables):
        lines.append("")
        lines.append("[" + ".".join(_key(p) for p in path) + "]")
    for k, v in scalars:
        lines.append(f"{_key(k)} = {_toml_value(v)}")
    for k, v in tables:
        _dump_table(v, path + [k], lines)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)  # shortest repr round-trips exactly; always has '.', 'e' or both
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):  # an inline table (an entry of an array of tables)
        return "{" + ", ".join(f"{_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"dump_toml: cannot write {type(v).__name__} {v!r}")


def _toml_str(s: str) -> str:
    out = ['"']
    for ch in s:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def find_key(name: str, cls: type = RunConfig) -> str | None:
    """The dotted path of the first field called `name` in the tree (breadth first), or None.

    Lets the CLI map a flag to wherever the lead puts its field (e.g. `touchdown_adaptation`)."""
    from vsloco.sim.resolve import type_hints
    queue: list[tuple[type, str]] = [(cls, "")]
    while queue:
        current, prefix = queue.pop(0)
        hints = type_hints(current)
        for f in dataclasses.fields(current):
            if f.name == name:
                return _join(prefix, f.name)
            sub = _dataclass_of(hints[f.name])
            if sub is not None:
                queue.append((sub, _join(prefix, f.name)))
    return None


# --------------------------------------------------------------------------- describing

UNIT_PATTERN = re.compile(r"([^\s,'\"][^\s,]*?|\([^)]*\)[^\s,]*|cost per [^\s,]+)[.,](?:\s|$)")
"""How a field docstring starts with its unit: "m. ...", "Nm/rad. ...", "-. ..." (the run's
fields), "s, ...", "(N/m / (Nm/rad))^2, ...", "cost per m^2, ..." (the formulations')."""
MAX_UNIT_CHARS = 24
"""The longest unit ("(N/m / (Nm/rad))^2" has 18 characters); a longer first word is not one."""
DOC_WIDTH = 100


@dataclasses.dataclass(frozen=True)
class KeyDoc:
    """One configuration key as `vsloco config` prints it."""

    key: str
    value: Any
    """The resolved value (`MISSING` for the fields of an array of tables' entries)."""
    default: Any
    unit: str | None
    range: tuple[float, float] | None
    doc: str


MISSING = object()


def field_unit(doc: str) -> str | None:
    """The unit a field docstring starts with, or None (a text field, a flag)."""
    match = UNIT_PATTERN.match(doc)
    return match.group(1) if match is not None and len(match.group(1)) <= MAX_UNIT_CHARS else None


def key_docs(cfg: Any, defaults: Any, prefix: str = "") -> list[KeyDoc]:
    """Every leaf key of the tree `cfg` with its default (the same key in `defaults`), unit,
    range and docstring (`sim.resolve.field_docs`, `field_ranges`); the fields of an array of
    tables' entries are listed once as KEY[].FIELD, with the entry class's defaults."""
    from vsloco.sim.resolve import field_docs, field_ranges, tree_fields
    out: list[KeyDoc] = []
    cls = type(cfg)
    docs, ranges = field_docs(cls), field_ranges(cls)
    for name, _tp, sub in tree_fields(cls):
        key, value = _join(prefix, name), getattr(cfg, name)
        default = getattr(defaults, name) if defaults is not None else MISSING
        if sub is not None and dataclasses.is_dataclass(value):
            out += key_docs(value, None if default is MISSING else default, key)
            continue
        doc = docs.get(name, "")
        unit = field_unit(doc)
        if unit is not None:
            doc = doc[len(unit) + 1:].lstrip()
        out.append(KeyDoc(key, value, default, unit, ranges.get(name), doc))
        if sub is not None:  # an array of tables ([[sim.pushes]]): its entries' fields, with no value
            out += [dataclasses.replace(e, value=MISSING) for e in key_docs(sub(), sub(), f"{key}[]")]
    return out


def _shown_value(value: Any) -> str:
    return "-" if value is MISSING else _toml_value(_plain(value))


def _format_key(entry: KeyDoc, with_value: bool) -> list[str]:
    import textwrap
    facts = ([f"unit {entry.unit}"] if entry.unit else []) + [f"default {_shown_value(entry.default)}"]
    if entry.range is not None:
        facts.append("range [" + ", ".join(str(b) if isinstance(b, int) else f"{b:g}" for b in entry.range) + "]")
    head = f"{entry.key} = {_shown_value(entry.value)}" if with_value else entry.key
    lines = [head, "    " + " | ".join(facts)]
    lines += textwrap.wrap(entry.doc, DOC_WIDTH, initial_indent="    ", subsequent_indent="    ")
    return lines


def describe_config(cfg: RunConfig, defaults: RunConfig, key: str | None = None) -> str:
    """The text of `vsloco config [KEY]`: every key of `cfg` (or the one dotted `key`, or the
    keys of the section `key`) with its value, unit, default, range and docstring. An unknown
    key is a ConfigError naming it (and the nearest known keys)."""
    import difflib
    entries = key_docs(cfg, defaults)
    if key is not None:
        key = key.strip()
        chosen = [e for e in entries if e.key == key or e.key.startswith(key + ".") or e.key.startswith(key + "[]")]
        if not chosen:
            near = difflib.get_close_matches(key, [e.key for e in entries], n=3)
            hint = f" (nearest: {', '.join(near)})" if near else ""
            raise ConfigError(f"config KEY {key!r}: no such key or section{hint}; `vsloco config` lists them")
        entries = chosen
    lines = ["# the resolved configuration (defaults < --config FILE < --set); per key: unit, default, "
             "range, docstring"]
    for entry in entries:
        lines += _format_key(entry, with_value=entry.value is not MISSING)
    return "\n".join(lines)
