"""Reading a user's TOML file (a configuration or a terrain) with every size bounded.

`read_toml` refuses, with one line (`InputFileError`, a ValueError), what would block, exhaust
memory or crash the parser: anything but a regular file (a FIFO blocks for ever, /dev/zero never
ends), a file over `MAX_FILE_BYTES`, text that is not UTF-8 or not TOML, nesting deeper than
`MAX_DEPTH`, and integers past 64 bits.
"""
from __future__ import annotations

import stat
import tomllib
from pathlib import Path
from typing import Any, Mapping

MAX_FILE_BYTES = 4_000_000
"""Largest file read: a full configuration is about 5 kB; a terrain file of `MAX_BOXES`
(20,000) boxes at about 80 bytes each is 1.6 MB."""
MAX_DEPTH = 8
"""Deepest nesting of tables and lists read (the configuration tree is five deep,
sim.pushes[i].force_N; a terrain file three, box[k].size)."""
INT_BITS = 64
"""Integers read must fit in 64 bits (every integer field's range lies inside)."""


class InputFileError(ValueError):
    """A file that is not read; the message is one line naming the file."""


def _one_line(text: Any) -> str:
    return " ".join(str(text).split())


def read_bounded(path: Path, what: str) -> bytes:
    """The bytes of the regular file `path` of at most MAX_FILE_BYTES; InputFileError (one
    line starting with `what`) for anything else."""
    path = Path(path)
    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file (a FIFO or a device)"
            raise InputFileError(f"{what}: {path} is {kind}")
        if info.st_size > MAX_FILE_BYTES:
            raise InputFileError(f"{what}: {path} is {info.st_size} bytes, more than {MAX_FILE_BYTES}")
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise InputFileError(f"{what}: file not found: {path}") from None
    except OSError as exc:
        raise InputFileError(f"{what}: cannot read {path}: {_one_line(exc.strerror or exc)}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise InputFileError(f"{what}: {path} is more than {MAX_FILE_BYTES} bytes")
    return raw


def parse_toml(text: str, where: str) -> dict[str, Any]:
    """tomllib.loads(text) with its nesting and integers bounded; InputFileError (one line
    starting with `where`) otherwise."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"{where} is not valid TOML: {_one_line(exc)}") from None
    except RecursionError:
        raise InputFileError(f"{where}: nested deeper than {MAX_DEPTH} tables or lists") from None
    except ValueError:  # an integer past Python's conversion limit (4300 digits)
        raise InputFileError(f"{where}: an integer of thousands of digits does not fit in {INT_BITS} bits") from None
    _check_plain(data, where, 0)
    return data


def _check_plain(value: Any, where: str, depth: int) -> None:
    if depth > MAX_DEPTH:
        raise InputFileError(f"{where}: nested deeper than {MAX_DEPTH} tables or lists")
    if isinstance(value, Mapping):
        for v in value.values():
            _check_plain(v, where, depth + 1)
    elif isinstance(value, list):
        for v in value:
            _check_plain(v, where, depth + 1)
    elif isinstance(value, int) and not isinstance(value, bool) and not -2**(INT_BITS - 1) <= value < 2**(INT_BITS - 1):
        raise InputFileError(f"{where}: an integer of {len(str(abs(value)))} digits does not fit in {INT_BITS} bits")


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """The tables of the TOML file `path` (`read_bounded`, `parse_toml`)."""
    raw = read_bounded(path, what)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputFileError(f"{what}: {path} is not UTF-8 text") from None
    return parse_toml(text, f"{what}: {path}")
