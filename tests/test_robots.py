"""Robots as input (controller/robots.py): the robot files, CENTAURO's two descriptions against each
other, no robot's names in the controller, formulation and simulation code, and the point-foot
robots of example-robot-data (skipped without the extra vsloco[robots])."""
from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from vsloco.controller import robots
from vsloco.controller.model import RobotModel
from vsloco.controller.robots import RobotFileError, read_robot_file, robot_names, robot_spec

ROOT = Path(__file__).resolve().parents[1]


def _has_extra() -> bool:
    try:
        robots.example_robot_data_dir()
    except RobotFileError:
        return False
    return True


needs_extra = pytest.mark.skipif(not _has_extra(), reason="example-robot-data not installed (vsloco[robots])")


# --------------------------------------------------------------------------- robot files


def test_every_robot_file_reads_and_says_where_its_figures_come_from():
    assert {"centauro", "centauro_erd", "hyq", "anymal_c", "solo12"} <= set(robot_names())
    for name in robot_names():
        spec = robot_spec(name)
        assert spec.n_legs == 4 and len(spec.leg_joints) >= 3
        assert set(spec.variable_stiffness) <= set(spec.leg_joints)
        for key in ("description", "contact_radius", "variable_stiffness", "torque_limits", "gains"):
            assert spec.sources.get(key), f"{name}: no source for {key}"
        if spec.description == "example-robot-data":
            assert spec.sources.get("stance") or spec.sources.get("stand_height") or name == "centauro_erd"


@pytest.mark.parametrize("text, words", [
    ("title = 1\nfoo = 2\n", "unknown key 'foo'"),
    ('description = "cad"\n', "description: must be one of"),
    ('description = "table"\nurdf = "x.urdf"\nbase_link = "b"\nlegs = []\n', "legs: must be a non-empty list"),
])
def test_a_bad_robot_file_is_one_line_naming_the_key(tmp_path, text, words):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(RobotFileError, match=re.escape(words)) as info:
        read_robot_file(path)
    assert "\n" not in str(info.value) and "bad.toml" in str(info.value)


def test_an_unknown_robot_names_the_robots_there_are():
    with pytest.raises(RobotFileError, match="robots: .*centauro"):
        robot_spec("rhex")


def test_a_robot_files_config_lies_under_the_users_and_gains_must_fit_its_legs():
    from vsloco.studies.config_io import ConfigError, load_run_config
    cfg = load_run_config(None, {"robot": "hyq"})
    assert cfg.controller.stand_height == 0.60 and cfg.controller.gains.kp_high == (1000.0, 1000.0)
    assert cfg.ik.nv == 18 and cfg.ik.n_task1 == 18 and cfg.stiffness_qp.pitch_joints == (1, 2)
    assert load_run_config(None, {"robot": "hyq", "controller.stand_height": 0.58}).controller.stand_height == 0.58
    with pytest.raises(ConfigError, match="kp_high: 3 values, robot 'hyq' has 2"):
        load_run_config(None, {"robot": "hyq", "controller.gains.kp_high": [1.0, 2.0, 3.0]})
    default = load_run_config(None, {})
    assert default.robot == "centauro" and default.ik.n_task1 == 22 and default.ik.nv == 26


def test_a_missing_extra_is_one_line_naming_it(monkeypatch, capsys):
    from importlib import metadata

    from vsloco.studies import cli

    def missing(name):
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(robots.metadata, "distribution", missing)
    robots._example_description.cache_clear()
    with pytest.raises(RobotFileError, match=re.escape('pip install "vsloco[robots]"')):
        RobotModel(spec="hyq")
    assert cli.main(["sim", "--robot", "anymal_c", "--duration", "0.1", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "vsloco[robots]" in err[0]


# --------------------------------------------------------------------------- no robot in the code


ROBOT_WORDS = re.compile(r"centauro|hyq|anymal|solo|pelvis|wheel|hip_yaw|hip_pitch|knee_pitch|ankle_pitch|"
                         r"ankle_yaw|\bhaa\b|\bhfe\b|\bkfe\b", re.I)
ROBOT_NUMBERS = (0.078, 0.124, 0.02175, 0.0175, 113.66, 64.892938, 117.118, 86.774, 52.135, 0.09835, 0.14435)
"""Dimensions of the robots' descriptions (contact radii, masses, the wheel's offset)."""
ALLOWED = {
    ("controller/robots.py", "centauro"): "DEFAULT_ROBOT, the default robot's name",
    ("controller/ik_tasks.py", "hip_yaw_max"): "a config key (ik_tasks.hip_yaw_max) kept for saved configs: it "
                                               "bounds the robot file's first yaw joint",
    ("controller/ik_tasks.py", "ankle_yaw_max"): "a config key, the second yaw joint's bound",
}
EXEMPT = {"controller/robot_description.py": "the shipped table's writer: robot data, as controller/robot/"}


def _code_words(tree: ast.AST):
    """(line, word) of the string literals that are not docstrings, and of the identifiers."""
    docs = {id(node.value) for node in ast.walk(tree)  # docstrings, and the field docs after fields
            if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            yield node.lineno, node.value
        elif isinstance(node, ast.Constant) and isinstance(node.value, float):
            yield node.lineno, node.value
        elif isinstance(node, ast.Name):
            yield node.lineno, node.id
        elif isinstance(node, ast.Attribute):
            yield node.lineno, node.attr
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            yield node.lineno, node.name
        elif isinstance(node, ast.arg):
            yield node.lineno, node.arg


def test_the_controller_formulations_and_sim_name_no_robot():
    """Robot names, their joints' and links' names and their descriptions' dimensions live in the
    robot files (controller/robot/) and the shipped table's writer, not in the code. Docstrings
    and comments may name CENTAURO (where a default comes from); code may not."""
    hits = []
    for folder in ("controller", "formulations", "sim"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel in EXEMPT:
                continue
            for line, word in _code_words(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(word, float):
                    if any(abs(word - x) < 1e-12 for x in ROBOT_NUMBERS):
                        hits.append(f"{rel}:{line}: {word!r}")
                    continue
                match = ROBOT_WORDS.search(word)
                if match and (rel, match.group(0).lower()) not in ALLOWED and (rel, word) not in ALLOWED:
                    hits.append(f"{rel}:{line}: {word[:60]!r}")
    assert not hits, hits


# --------------------------------------------------------------------------- CENTAURO's two descriptions


def _elements(name: str, tag: str) -> dict[str, ET.Element]:
    root = ET.fromstring(robots.description_text(robot_spec(name)))
    return {e.get("name"): e for e in root.findall(tag)}


def _floats(text: str | None) -> np.ndarray:
    return np.array([float(x) for x in (text or "0 0 0").split()])


def _inertial(link: ET.Element) -> tuple[float, np.ndarray, np.ndarray]:
    i = link.find("inertial")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    return (float(i.find("mass").get("value")), _floats(i.find("origin").get("xyz")),
            np.array([float(i.find("inertia").get(k)) for k in keys]))


@needs_extra
def test_centauros_two_descriptions_agree_on_the_legs_and_differ_where_stated():
    """Row by row (docs/robots.md): the leg joints (origins, axes, limits) and the links hip1 to
    ankle1 are the same to 1e-9; the ankle's second link, the wheel and the upper body differ by
    the amounts measured here, within the stated tolerances."""
    table, erd = robot_spec("centauro"), robot_spec("centauro_erd")
    ja, jb = _elements("centauro", "joint"), _elements("centauro_erd", "joint")
    for name in table.joint_names():
        a, b = ja[name], jb[name]
        for tag, key in (("origin", "xyz"), ("origin", "rpy"), ("axis", "xyz")):
            assert np.allclose(_floats(a.find(tag).get(key)), _floats(b.find(tag).get(key)), atol=1e-9), (name, key)
        for key in ("lower", "upper", "effort", "velocity"):
            assert float(a.find("limit").get(key)) == float(b.find("limit").get(key)), (name, key)
    la, lb = _elements("centauro", "link"), _elements("centauro_erd", "link")
    for leg in range(1, 5):
        for link in ("hip1", "hip2", "knee", "ankle1"):
            (ma, ca, ia), (mb, cb, ib) = _inertial(la[f"{link}_{leg}"]), _inertial(lb[f"{link}_{leg}"])
            assert abs(ma - mb) < 1e-9 and np.allclose(ca, cb, atol=1e-9) and np.allclose(ia, ib, atol=1e-9)
        assert abs(_inertial(lb[f"ankle2_{leg}"])[0] - _inertial(la[f"ankle2_{leg}"])[0] - 0.6752576) < 1e-6
        assert abs(_inertial(lb[f"wheel_{leg}"])[0] - _inertial(la[f"wheel_{leg}"])[0] - 0.7452988) < 1e-6
        drop = _floats(jb[f"j_wheel_{leg}"].find("origin").get("xyz"))[2] - _floats(ja[f"j_wheel_{leg}"].find(
            "origin").get("xyz"))[2]
        assert abs(drop + 0.046) < 1e-9  # the wheel centre 4.6 cm lower under the ankle
    assert (table.contact_radius, erd.contact_radius) == (0.078, 0.124)
    a, b = RobotModel(), RobotModel(spec="centauro_erd")
    assert abs(a.mass - 113.6598) < 1e-3 and abs(b.mass - 117.1181) < 1e-3
    # the base body: the table's lumped pelvis against the pelvis with the locked upper body
    base_a, base_b = a.model.inertias[1], b.model.inertias[1]
    assert abs(base_a.mass - 64.892938) < 1e-9 and abs(base_b.mass - 62.6690) < 1e-3
    assert np.allclose(base_b.lever - base_a.lever, DIFF_BASE_COM_M, atol=1e-3)
    q = a.neutral()
    assert np.allclose(b.com_at(q) - a.com_at(q), (-0.00127, -0.00018, -0.01285), atol=2e-4)


DIFF_BASE_COM_M = (0.0077, -0.0002, 0.0599)
"""m. example-robot-data's pelvis with the locked upper body: its CoM minus the table's lumped
pelvis CoM, in the pelvis frame (measured: 6 cm higher, 8 mm ahead)."""


# --------------------------------------------------------------------------- point-foot robots


@needs_extra
@pytest.mark.parametrize("name", ["hyq", "anymal_c", "solo12"])
def test_a_point_foot_robot_stands_on_its_feet(tmp_path, name):
    """A 1 s stand: no fall, the feet carry the weight within 2%, every joint within 5 mrad of the
    nominal stance (the contact is stable with the robot file's parameters)."""
    from vsloco.sim import runner
    from vsloco.sim.runlog import load_log
    from vsloco.studies.config_io import load_run_config
    cfg = load_run_config(None, {"robot": name, "scenario": "stand", "duration": 1.0})
    summary = runner.run(cfg, tmp_path / "run", progress=False)
    assert not summary["fell"] and summary["solver_failures"] == 0
    log = load_log(tmp_path / "run" / "log.npz")
    weight = RobotModel(spec=name).mass * 9.81
    assert abs(log["f_true"][-1][2::3].sum() - weight) < 0.02 * weight
    assert np.abs(log["q_des"][-1] - log["q"][-1]).max() < 5e-3


@needs_extra
def test_pinocchios_joint_order_is_mapped_to_the_robot_files():
    """HyQ's URDF tree orders its legs lf, lh, rf, rh (children by joint name): the model maps
    them to the robot file's lf, rf, lh, rh, so the knees' limits fall where the file says."""
    model = RobotModel(spec="hyq")
    assert model._pv is not None
    knees = model.q_max[2::3]
    assert np.all(knees[:2] < 0) and np.all(model.q_min[2::3][2:] > 0)
    q = model.neutral()
    q[7 + 3 * 2 + 2] = 1.0  # lh knee
    assert np.allclose(model.integrate(q, np.zeros(model.model.nv), 0.1), q)


@pytest.mark.parametrize("text, words", [
    ('joint_name = "{side}_{joint}"', "joint_name: '{side}_{joint}' may use only"),
    ('legs = ["LF", "LF", "LB", "RB"]', "legs: names must be distinct"),
    ("shank_task = true", "shank_task needs roles.yaw_joints"),
])
def test_a_robot_file_with_unusable_names_is_refused_in_one_line(tmp_path, text, words):
    base = (Path(robots.robot_dir()) / "hyq.toml").read_text()
    key = text.split(" = ")[0]
    lines = [line for line in base.splitlines() if not line.startswith(f"{key} =")]
    path = tmp_path / "mine.toml"
    path.write_text(text + "\n" + "\n".join(lines) + "\n")
    with pytest.raises(RobotFileError, match=re.escape(words)) as info:
        read_robot_file(path)
    assert "\n" not in str(info.value)


@needs_extra
def test_what_a_robot_cannot_take_is_refused_in_one_line(capsys):
    from vsloco.studies import cli
    assert cli.main(["sim", "--robot", "centauro_erd", "--set", "sim.robot.pelvis_mass_scale=1.1",
                     "--duration", "0.1"]) == 2
    assert "mass and CoM knobs" in capsys.readouterr().err
    assert cli.main(["study", "paper", "--robot", "solo12", "--duration", "0.1", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "population, step-height" in err[0]
    assert cli.main(["sim", "--robot", "hyq", "--set", "sim.contact.effective_mass=1.5", "--duration", "0.1"]) == 2
    assert "present 0.2 kg" in capsys.readouterr().err
