"""Terrains made of boxes: the built-in `flat` and `steps`, or any TOML file listing boxes.

A terrain file:

    ground = true            # optional (default true): add the flat ground whose top is z = 0
    friction = 0.8           # optional: overrides the configured ground friction

    [[box]]
    position = [1.0, 0.0, 0.03]   # centre of the box, m (world)
    size = [0.8, 2.0, 0.06]       # edge lengths, m

The `steps` terrain is the paper's workspace (Sec. 4.2, Figure 5): a 6 cm step, then a 4 cm step
on top of it. The robot starts with its front feet 0.35 m before the first riser. The first step
exposes 0.8 m of tread before the second riser: more than the 0.5 m between front and back feet
plus a wheel, so the robot can stand with its front feet on the first step and its back feet on
the ground, and later with front feet on the second step and back feet on the first. The second
step is 1.6 m deep, so the whole robot can stand on top.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsloco.sim.input_files import InputFileError, read_toml


class TerrainError(ValueError):
    """A terrain name or file that cannot be used (one-line message naming the file and key)."""


@dataclass(frozen=True)
class Box:
    position: tuple[float, float, float]
    """m. Centre of the box in the world."""
    size: tuple[float, float, float]
    """m. Edge lengths along x, y, z."""

    @property
    def top(self) -> float:
        return self.position[2] + self.size[2] / 2

    def contains_xy(self, x: float, y: float) -> bool:
        return (abs(x - self.position[0]) <= self.size[0] / 2
                and abs(y - self.position[1]) <= self.size[1] / 2)


GROUND = Box(position=(0.0, 0.0, -0.05), size=(40.0, 40.0, 0.1))
"""Flat ground: top at z = 0."""

STEP1_X, STEP2_X, STEPS_END_X = 0.60, 1.40, 3.00
STEP1_HEIGHT, STEP2_HEIGHT = 0.06, 0.04


@dataclass(frozen=True)
class Terrain:
    name: str
    boxes: tuple[Box, ...]
    friction: float | None = None
    """Overrides the configured friction when the terrain file sets one."""

    @functools.cached_property
    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Box centres' xy, half sizes' xy and tops: `height_at` runs every control tick."""
        pos = np.array([b.position for b in self.boxes], dtype=float).reshape(-1, 3)
        size = np.array([b.size for b in self.boxes], dtype=float).reshape(-1, 3)
        return pos[:, :2], size[:, :2] / 2, pos[:, 2] + size[:, 2] / 2

    def height_at(self, x: float, y: float) -> float:
        """Height of the highest box top under (x, y); -inf over a hole."""
        centre, half, top = self._arrays
        inside = np.all(np.abs(np.array([x, y]) - centre) <= half, axis=1)
        return float(top[inside].max()) if inside.any() else -math.inf


def flat() -> Terrain:
    return Terrain("flat", (GROUND,))


def steps() -> Terrain:
    width = 2.0
    h1, h2 = STEP1_HEIGHT, STEP1_HEIGHT + STEP2_HEIGHT
    step1 = Box(((STEP1_X + STEPS_END_X) / 2, 0.0, h1 / 2), (STEPS_END_X - STEP1_X, width, h1))
    step2 = Box(((STEP2_X + STEPS_END_X) / 2, 0.0, h1 + STEP2_HEIGHT / 2), (STEPS_END_X - STEP2_X, width, STEP2_HEIGHT))
    return Terrain("steps", (GROUND, step1, step2))


BUILTIN = {"flat": flat, "steps": steps}


EXTENT = 1000.0
"""m. Largest |coordinate| and edge length of a box in a terrain file."""
MAX_BOXES = 20_000
"""Most boxes in a terrain file: every planner tick measures each box's distance to the robot
(`World.update_terrain`, under rigid contact)."""
MAX_FRICTION = 5.0
"""-. Largest friction coefficient of a terrain file (as `sim.friction`)."""


def _vec3(path: Path, key: str, value) -> tuple[float, float, float]:
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise TerrainError(f"terrain file {path}: {key} must be a list of 3 numbers")
    if not all(math.isfinite(v) and abs(v) <= EXTENT for v in value):
        raise TerrainError(f"terrain file {path}: {key} must be finite numbers within "
                           f"[-{EXTENT:g}, {EXTENT:g}] m, got {value}")
    return tuple(float(v) for v in value)


def load_terrain_file(path: str | Path) -> Terrain:
    path = Path(path)
    if not path.exists():
        raise TerrainError(f"terrain file {path}: not found")
    try:  # a regular file of bounded size, depth and integers (a FIFO or a device is refused)
        data = read_toml(path, "terrain file")
    except InputFileError as exc:
        raise TerrainError(str(exc)) from None
    unknown = set(data) - {"ground", "friction", "box"}
    if unknown:
        raise TerrainError(f"terrain file {path}: unknown key '{sorted(unknown)[0]}'")
    ground = data.get("ground", True)
    if not isinstance(ground, bool):
        raise TerrainError(f"terrain file {path}: ground must be true or false")
    friction = data.get("friction")
    if friction is not None and (isinstance(friction, bool) or not isinstance(friction, (int, float))
                                 or not 0 <= friction <= MAX_FRICTION):
        raise TerrainError(f"terrain file {path}: friction must be a number within [0, {MAX_FRICTION:g}], "
                           f"got {friction!r}")
    raw = data.get("box", [])
    if not isinstance(raw, list):
        raise TerrainError(f"terrain file {path}: box must be an array of tables ([[box]])")
    if len(raw) > MAX_BOXES:
        raise TerrainError(f"terrain file {path}: {len(raw)} boxes, more than {MAX_BOXES}")
    boxes = [GROUND] if ground else []
    for k, entry in enumerate(raw):
        if not isinstance(entry, dict):
            raise TerrainError(f"terrain file {path}: box[{k}] must be a table")
        extra = set(entry) - {"position", "size"}
        if extra:
            raise TerrainError(f"terrain file {path}: box[{k}]: unknown key '{sorted(extra)[0]}'")
        for key in ("position", "size"):
            if key not in entry:
                raise TerrainError(f"terrain file {path}: box[{k}]: missing {key}")
        size = _vec3(path, f"box[{k}].size", entry["size"])
        if min(size) <= 0:
            raise TerrainError(f"terrain file {path}: box[{k}].size must be positive")
        boxes.append(Box(_vec3(path, f"box[{k}].position", entry["position"]), size))
    if not boxes:
        raise TerrainError(f"terrain file {path}: no boxes and no ground")
    return Terrain(path.stem, tuple(boxes), None if friction is None else float(friction))


def get_terrain(spec: str) -> Terrain:
    """'flat', 'steps', or the path of a TOML terrain file."""
    if spec in BUILTIN:
        return BUILTIN[spec]()
    if spec.endswith(".toml") or Path(spec).exists():
        return load_terrain_file(spec)
    raise TerrainError(f"terrain '{spec}': not one of {', '.join(BUILTIN)} and not a .toml file")
