"""Config tree loading: TOML + overrides -> RunConfig, errors as one-line ConfigError."""
from __future__ import annotations

import dataclasses
import tomllib

import pytest

from vsloco.sim.config import RunConfig
from vsloco.studies.config_io import (ConfigError, config_to_dict, dump_toml, find_key,
                                      load_config, save_config)


def _write(tmp_path, text, name="cfg.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _error(path, overrides=None) -> str:
    with pytest.raises(ConfigError) as info:
        load_config(path, overrides or {})
    message = str(info.value)
    assert "\n" not in message
    return message


def test_defaults_without_file():
    assert load_config(None, {}) == RunConfig()


def test_file_values_and_int_for_float(tmp_path):
    path = _write(tmp_path, 'duration = 2\nmode = "low"\n[controller.gains]\n'
                            'kp_high = [1500, 1500, 800]\n[sim]\nfriction = 0.6\n')
    cfg = load_config(path, {})
    assert cfg.duration == 2.0 and isinstance(cfg.duration, float)
    assert cfg.mode == "low"
    assert cfg.controller.gains.kp_high == (1500.0, 1500.0, 800.0)
    assert all(isinstance(v, float) for v in cfg.controller.gains.kp_high)
    assert cfg.sim.friction == 0.6
    # untouched siblings keep their defaults
    assert cfg.controller.gains.kp_low == RunConfig().controller.gains.kp_low


def test_overrides_win_over_file(tmp_path):
    path = _write(tmp_path, 'duration = 2.0\nseed = 3\n')
    cfg = load_config(path, {"duration": 7.5, "seed": None,
                             "controller.estimator.f_up": 60})
    assert cfg.duration == 7.5
    assert cfg.seed == 3  # None means "flag not given"
    assert cfg.controller.estimator.f_up == 60.0


def test_unknown_key_names_dotted_key_and_file(tmp_path):
    path = _write(tmp_path, "[controller.gains]\nkp_hgh = [1, 2, 3]\n")
    message = _error(path)
    assert "unknown key 'controller.gains.kp_hgh'" in message
    assert str(path) in message


def test_unknown_table(tmp_path):
    assert "'planer'" in _error(_write(tmp_path, "[planer]\nx = 1\n"))


@pytest.mark.parametrize("text, key, expected", [
    ('duration = "long"\n', "duration", "float"),
    ("seed = true\n", "seed", "int"),
    ("seed = 1.5\n", "seed", "int"),
    ("[sim]\nfriction = false\n", "sim.friction", "float"),
    ("mode = 3\n", "mode", "str"),
    ("[sim.robot]\npelvis_com_offset = [0.0, 0.1]\n", "sim.robot.pelvis_com_offset", "3 floats"),
    ("[controller.gains]\nkp_high = 5.0\n", "controller.gains.kp_high", "list"),
    ('[controller.gains]\nkp_yaw = [1.0, "a"]\n', "controller.gains.kp_yaw", "float"),
    ("[controller]\ngains = 1.0\n", "controller.gains", "table"),
])
def test_wrong_type_names_key_and_type(tmp_path, text, key, expected):
    message = _error(_write(tmp_path, text))
    assert f"config: {key}: expected" in message
    assert expected in message


def test_negative_stiffness_surfaces_validation(tmp_path):
    path = _write(tmp_path, "[controller.gains]\nkp_high = [-1, 2000, 1000]\n")
    message = _error(path)
    assert "controller.gains.kp_high" in message
    assert "must be within [0," in message  # the range, checked before the field's own checks


def test_validation_of_root_field():
    assert "scenario" in _error(None, {"scenario": "run"})


def test_e_max_must_be_positive():
    key = find_key("e_max") or find_key("E_max")
    if key is None:
        pytest.skip("RunConfig has no E_max field yet (the lead adds the stiffness_qp params)")
    for bad in (0.0, -5.0):
        message = _error(None, {key: bad})
        assert key.rsplit(".", 1)[-1] in message


def test_missing_file_names_file(tmp_path):
    path = tmp_path / "nope.toml"
    message = _error(path)
    assert str(path) in message and "not found" in message


def test_toml_syntax_error_names_file(tmp_path):
    path = _write(tmp_path, "[controller\nkp = 1\n")
    message = _error(path)
    assert str(path) in message and "TOML" in message


def _changed_config() -> RunConfig:
    base = RunConfig()
    gains = dataclasses.replace(base.controller.gains, kp_high=(1234.5, 0.1, 1e-7))
    controller = dataclasses.replace(base.controller, gains=gains, stand_height=0.8123456789)
    return dataclasses.replace(base, mode="variable", terrain='my "odd" terrain.toml',
                               duration=12.25, seed=42, controller=controller)


@pytest.mark.parametrize("make", [RunConfig, _changed_config])
def test_round_trip_through_toml(tmp_path, make):
    cfg = make()
    text = dump_toml(config_to_dict(cfg))
    assert tomllib.loads(text) == config_to_dict(cfg)
    path = save_config(cfg, tmp_path / "config.toml")
    assert load_config(path, {}) == cfg


def test_dump_toml_values():
    text = dump_toml({"a": 1, "b": [1.5, -2.0], "c": True, "d": "x\\y\n",
                      "t": {"inf": float("inf"), "u": {"v": 3}}})
    data = tomllib.loads(text)
    assert data == {"a": 1, "b": [1.5, -2.0], "c": True, "d": "x\\y\n",
                    "t": {"inf": float("inf"), "u": {"v": 3}}}


@dataclasses.dataclass(frozen=True)
class _Tank:
    """A sub-tree the loader has never heard of, as formulation params will be."""

    e_max: float = 5.0
    weights: tuple[float, ...] = (1.0, 2.0)
    enabled: bool = True

    def __post_init__(self):
        if not self.e_max > 0:
            raise ValueError(f"tank.e_max: must be positive, got {self.e_max}")


@dataclasses.dataclass(frozen=True)
class _Tree:
    tank: _Tank = dataclasses.field(default_factory=_Tank)
    label: str | None = None


def test_loader_is_generic_over_new_subtrees(tmp_path):
    path = _write(tmp_path, '[tank]\ne_max = 2\nweights = [1, 2, 3]\nenabled = false\n')
    cfg = load_config(path, {"label": "x"}, cls=_Tree)
    assert cfg == _Tree(tank=_Tank(e_max=2.0, weights=(1.0, 2.0, 3.0), enabled=False), label="x")
    with pytest.raises(ConfigError, match=r"tank\.e_max: must be positive"):
        load_config(None, {"tank.e_max": 0}, cls=_Tree)
    with pytest.raises(ConfigError, match=r"tank\.enabled: expected bool"):
        load_config(None, {"tank.enabled": 1}, cls=_Tree)
    assert find_key("e_max", _Tree) == "tank.e_max"
