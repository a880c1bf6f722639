"""The project's robot description: written from its table, shipped, and faithful to the reference."""
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from vsloco.controller.model import RobotModel
from vsloco.controller.robot_description import RobotParams, shipped_urdf_path, write_urdf

REFERENCE = Path(__file__).resolve().parents[1] / ".." / "shared" / "reference" / "centauro_legs.urdf"


def test_shipped_description_is_what_the_table_writes():
    assert shipped_urdf_path().read_text() == write_urdf()


def _floats(s):
    return np.array([float(x) for x in s.split()])


@pytest.mark.skipif(not REFERENCE.exists(), reason="reference description not beside the checkout")
def test_description_matches_reference_figures():
    ref = ET.parse(REFERENCE).getroot()
    ours = ET.fromstring(write_urdf())
    for tag in ("joint", "link"):
        a = {e.get("name"): e for e in ref.findall(tag)}
        b = {e.get("name"): e for e in ours.findall(tag)}
        assert set(a) == set(b)
    joints = {e.get("name"): e for e in ours.findall("joint")}
    for j in ref.findall("joint"):
        mine = joints[j.get("name")]
        assert mine.get("type") == j.get("type")
        for sub in ("origin", "axis", "limit"):
            if j.find(sub) is None:
                continue
            for key, val in j.find(sub).attrib.items():
                assert np.allclose(_floats(val), _floats(mine.find(sub).get(key)), atol=1e-9), (j.get("name"), sub, key)
    links = {e.get("name"): e for e in ours.findall("link")}
    for lk in ref.findall("link"):
        ia, ib = lk.find("inertial"), links[lk.get("name")].find("inertial")
        assert np.isclose(float(ia.find("mass").get("value")), float(ib.find("mass").get("value")))
        assert np.allclose(_floats(ia.find("origin").get("xyz")), _floats(ib.find("origin").get("xyz")), atol=1e-9)
        for key, val in ia.find("inertia").attrib.items():
            assert np.isclose(float(val), float(ib.find("inertia").get(key)), rtol=1e-7, atol=1e-12)


def test_mass_table_scales_without_editing_xml():
    base = RobotModel()
    heavy = RobotModel(RobotParams(pelvis_mass_scale=1.1, pelvis_com_offset=(0.02, 0.0, 0.0)))
    assert np.isclose(base.mass, 113.66, atol=0.01)
    assert np.isclose(heavy.mass - base.mass, 0.1 * 64.892938, atol=1e-6)
    q = base.neutral()
    assert heavy.com_at(q)[0] > base.com_at(q)[0] + 0.01


def test_bad_robot_params_name_the_field():
    with pytest.raises(ValueError, match="pelvis_mass_scale"):
        RobotParams(pelvis_mass_scale=0.0)
