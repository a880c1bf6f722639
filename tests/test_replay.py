"""The Rerun replay of a run, read back with the SDK's own reader (rerun.chunk.RrdReader).

One short closed-loop walk up to the first riser (variable stiffness, so every channel the
replay draws is logged, and long enough for the first touchdowns) is written once; the tests
compare what the .rrd holds with the log: one frame per log row on every temporal entity, the
series' values, the forces at the logged instants, the link poses against pinocchio's forward
kinematics of the controller's model, the swing-leg colours and the touchdown markers.
"""
import numpy as np
import pytest

rr = pytest.importorskip("rerun", reason='the replay tests need vsloco[replay]')
from rerun.chunk import RrdReader  # noqa: E402

from factories import short_walk  # noqa: E402
from vsloco.studies import cli, replay  # noqa: E402

WALK_S = 2.4  # the first front-left swing meets the riser (step-up) and lands (early) before this


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    _, log, folder = short_walk(tmp_path_factory, "replay", mode="variable", terrain="steps",
                                duration=WALK_S)
    path = replay.write_replay(folder)
    return log, folder, path, read_rrd(path)


def read_rrd(path):
    """{entity: {"static": {component: value}, "t": ns (n,), component: [row values]}} with the
    temporal rows of each entity in time order."""
    out: dict = {}
    for chunk in RrdReader(path).stream().to_chunks():
        batch = chunk.to_record_batch()
        ent = out.setdefault(chunk.entity_path, {"static": {}, "rows": []})
        names = [n for n in batch.schema.names if ":" in n]
        if chunk.is_static:
            for n in names:
                ent["static"][n] = batch.column(n).to_pylist()[-1]
            continue
        t = batch.column(replay.TIMELINE).cast("int64").to_numpy()
        cols = {n: batch.column(n).to_pylist() for n in names}
        ent["rows"].extend((t[i], {n: cols[n][i] for n in names}) for i in range(len(t)))
    for ent in out.values():
        rows = sorted(ent.pop("rows"), key=lambda r: r[0])
        ent["t"] = np.array([r[0] for r in rows], dtype=np.int64)
        for n in {k for _, comps in rows for k in comps}:
            ent[n] = [comps.get(n) for _, comps in rows]
    return out


def frames(ent, component):
    """The times of an entity's rows that hold `component`."""
    return ent["t"][[v is not None for v in ent[component]]]


def _ns(t):
    return np.round(np.asarray(t) * 1e9).astype(np.int64)


def test_the_run_reaches_the_riser_and_lands(run):
    log, *_ = run
    kinds = {e["kind"] for e in log["meta"]["touchdowns"]}
    assert {"step-up", "early"} <= kinds, kinds


def test_every_temporal_entity_has_one_frame_per_log_row(run):
    log, _, _, rrd = run
    t = _ns(log["t"])
    links = [f"/world/robot/{lk.name}" for lk in replay.urdf_links(replay.robot_urdf())]
    assert len(links) == 1 + 4 * 6
    drawn = {**{lk: "Transform3D:translation" for lk in links},
             "/world/forces/true": "Arrows3D:vectors", "/world/forces/estimated": "Arrows3D:vectors",
             "/world/com/measured": "Points3D:positions", "/world/com/reference": "Points3D:positions",
             "/world/zmp": "Points3D:positions", "/world/support_polygon": "LineStrips3D:strips",
             "/world/footholds/planned": "Points3D:positions"}
    series = {"/" + p: "Scalars:scalars" for p in replay.series_entities(log)}
    assert len(series) == 4 * 2 + 12 + 4 + 12 + 20 + 8 + 2  # every group of the issue is there
    for entity, component in {**drawn, **series}.items():
        assert entity in rrd, entity
        np.testing.assert_array_equal(frames(rrd[entity], component), t, err_msg=entity)


def test_series_hold_the_logged_values(run):
    log, _, _, rrd = run
    for path, values in replay.series_entities(log).items():
        got = np.array([v[0] for v in rrd["/" + path]["Scalars:scalars"]])
        np.testing.assert_array_equal(got, values, err_msg=path)  # float64 both ways, NaN included
    i = 3 * 1 + 2  # RF's true vertical force is the log's f_true z of leg 1
    np.testing.assert_array_equal([v[0] for v in rrd["/plots/fz/RF/true"]["Scalars:scalars"]], log["f_true"][:, i])


def test_forces_are_the_logged_forces_at_the_logged_instants(run):
    log, _, _, rrd = run
    n = len(log["t"])
    for name, entity in (("f_true", "true"), ("f_est", "estimated")):
        ent = rrd[f"/world/forces/{entity}"]
        vec = np.array(ent["Arrows3D:vectors"], dtype=float)
        org = np.array(ent["Arrows3D:origins"], dtype=float)
        assert vec.shape == org.shape == (n, 4, 3)
        # float32 in the file: 1000 N is stored to ~6e-5 N
        np.testing.assert_allclose(vec / replay.FORCE_SCALE, log[name].reshape(n, 4, 3), rtol=1e-6, atol=1e-3)
        np.testing.assert_allclose(org, log["feet_pos"].reshape(n, 4, 3), atol=1e-6)
    assert np.abs(log["f_true"][:, 2::3]).max() > 100.0  # the comparison saw real loads


def _matrix(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_link_poses_equal_pinocchio_forward_kinematics(run):
    from vsloco.controller.model import RobotModel
    log, _, _, rrd = run
    model = RobotModel()
    rows = np.linspace(0, len(log["t"]) - 1, 9).astype(int)
    names = [lk.name for lk in replay.urdf_links(replay.robot_urdf())]
    worst = 0.0
    for row in rows:
        q = np.concatenate([log["base_pos"][row], log["base_quat"][row], log["q"][row]])
        model.update(q, np.zeros(26))
        for name in names:
            ent = rrd[f"/world/robot/{name}"]
            pose = model.data.oMf[model.model.getFrameId(name)]
            k = np.flatnonzero([v is not None for v in ent["Transform3D:translation"]])[row]
            p = np.array(ent["Transform3D:translation"][k], float).reshape(3)
            R = _matrix(np.array(ent["Transform3D:quaternion"][k], float).reshape(4))
            worst = max(worst, np.abs(p - pose.translation).max(), np.abs(R - pose.rotation).max())
    assert worst < 1e-6, worst


def test_swing_leg_is_highlighted_while_it_swings(run):
    log, _, _, rrd = run
    swing = np.nan_to_num(log["swing_leg"], nan=-1).astype(int)
    assert (swing == 0).any() and (swing == -1).any()
    t = _ns(log["t"])
    for leg in range(4):
        ent = rrd[f"/world/robot/knee_{leg + 1}"]
        colors = [c for c in ent["Capsules3D:colors"] if c is not None]
        at = frames(ent, "Capsules3D:colors")
        rows = np.searchsorted(t, at)
        # the colour changes exactly where this leg's swing starts or ends, and says which
        expected = [replay.SWING_COLOR if swing[r] == leg else replay.LEG_COLORS[leg] for r in rows]
        got = [tuple((c[0] >> s) & 255 for s in (24, 16, 8)) for c in colors]
        assert got == [tuple(e) for e in expected]
        assert at[0] == t[0]
    assert len(frames(rrd["/world/robot/knee_1"], "Capsules3D:colors")) >= 3  # LF's swing began and ended


def test_static_scene_terrain_and_wheels(run):
    from vsloco.controller.robot_description import WHEEL_RADIUS
    from vsloco.sim.terrain import get_terrain
    _, _, _, rrd = run
    boxes = get_terrain("steps").boxes
    terrain = rrd["/world/terrain"]["static"]
    assert len(terrain["Boxes3D:half_sizes"]) == len(boxes)
    np.testing.assert_allclose(sorted(map(tuple, terrain["Boxes3D:centers"])),
                               sorted(b.position for b in boxes), atol=1e-6)
    for leg in range(1, 5):
        wheel = rrd[f"/world/robot/wheel_{leg}"]["static"]
        np.testing.assert_allclose(wheel["Ellipsoids3D:half_sizes"], [[WHEEL_RADIUS] * 3], rtol=1e-6)


def test_touchdowns_are_markers_and_text(run):
    log, _, _, rrd = run
    events = log["meta"]["touchdowns"]
    for kind in {e["kind"] for e in events}:
        ts = [e["t"] for e in events if e["kind"] == kind]
        np.testing.assert_array_equal(rrd[f"/plots/touchdowns/{kind}"]["t"], _ns(ts))
    texts = [v[0] for v in rrd["/events"]["TextLog:text"]]
    assert len(texts) == len(events) and all("touchdown" in s for s in texts)
    taken = rrd["/world/footholds/taken"]["Points3D:positions"]
    assert [len(p) for p in taken] == list(range(1, len(events) + 1))
    np.testing.assert_allclose(taken[-1], [e["pos"] for e in events], atol=1e-6)


def test_support_polygon_is_the_hull_of_the_stance_feet():
    feet = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0.1], [0, 1, 0], ]], float)
    inner = np.array([[[0, 0, 0], [2, 0, 0], [1, 0.2, 0], [1, 1, 0]]], float)
    square = replay.support_polygons(feet, np.ones((1, 4), bool))[0]
    assert len(square) == 5 and np.array_equal(square[0], square[-1])
    assert {tuple(p) for p in square} == {tuple(p) for p in feet[0]}
    tri = replay.support_polygons(inner, np.ones((1, 4), bool))[0]
    assert len(tri) == 4 and not any(np.array_equal(p, inner[0, 2]) for p in tri)  # interior foot
    swing = replay.support_polygons(feet, np.array([[True, False, True, True]]))[0]
    assert not any(np.array_equal(p, feet[0, 1]) for p in swing)


def test_zmp_of_a_constant_acceleration_reference():
    t = np.linspace(0, 1, 201)
    a = np.array([0.4, -0.2])
    com = np.stack([0.1 + 0.5 * a[0] * t**2, 0.5 * a[1] * t**2, np.full_like(t, 0.8)], axis=1)
    feet = np.zeros((len(t), 4, 3))
    feet[:, :, 2] = 0.05
    zmp = replay.zmp_from_reference(t, com, feet, np.ones((len(t), 4), bool))
    inner = slice(2, -2)  # one-sided differences at the ends
    np.testing.assert_allclose(zmp[inner, :2], com[inner, :2] - (0.75 / replay.GRAVITY) * a, atol=1e-9)
    np.testing.assert_allclose(zmp[:, 2], 0.05)


def test_cli_replay_writes_the_file_and_says_where(run, tmp_path, capsys):
    _, folder, _, _ = run
    out = tmp_path / "again.rrd"
    assert cli.main(["replay", str(folder), "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    assert len(read_rrd(out)["/world/robot/pelvis"]["t"]) == len(np.load(folder / "log.npz")["t"])


@pytest.mark.parametrize("argv, needle", [
    (["replay", "{tmp}"], "no log.npz"),
    (["replay", "{tmp}/missing"], "not a folder"),
    (["replay", "{run}", "--out", "{tmp}/no/such/x.rrd"], "does not exist"),
    (["replay", "{run}", "--out", "{tmp}"], "is a folder"),
])
def test_cli_replay_bad_input_is_one_line(run, tmp_path, capsys, argv, needle):
    argv = [a.format(tmp=tmp_path, run=run[1]) for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_a_damaged_log_is_one_line(tmp_path, capsys):
    (tmp_path / "log.npz").write_bytes(b"not a zip")
    assert cli.main(["replay", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "log.npz: not a readable run log" in err and err.count("\n") == 1


def test_without_the_sdk_each_command_says_how_to_install_it(run, tmp_path, monkeypatch, capsys):
    import sys
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun now raises ImportError
    for argv in (["replay", str(run[1])],
                 ["sim", "--scenario", "stand", "--duration", "0.1", "--replay", "--out", str(tmp_path / "s")],
                 ["study", "paper", "--replay", "--out", str(tmp_path / "s")]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert 'pip install "vsloco[replay]"' in err and err.count("\n") == 1
    assert not (tmp_path / "s").exists()  # refused before the run folder is made


def test_sim_replay_writes_it_at_the_end_of_a_stand(tmp_path, capsys):
    out = tmp_path / "stand"
    assert cli.main(["sim", "--scenario", "stand", "--duration", "0.3", "--no-progress", "--no-figures",
                     "--replay", "--out", str(out)]) == 0
    assert f"replay: {out / replay.REPLAY_NAME}" in capsys.readouterr().out
    rrd = read_rrd(out / replay.REPLAY_NAME)
    n = len(np.load(out / "log.npz")["t"])
    assert len(frames(rrd["/world/robot/wheel_4"], "Transform3D:translation")) == n
    assert len(frames(rrd["/world/support_polygon"], "LineStrips3D:strips")) == n
    assert "/world/com/reference" not in rrd  # a stand logs no MPC reference: nothing is made up
    assert not (tmp_path / "stand" / "replay.rrd.tmp").exists()


def test_study_replays_are_written_into_each_run_folder(run, tmp_path):
    import shutil
    for name in ("a", "b"):
        (tmp_path / "study" / name).mkdir(parents=True)
        shutil.copy(run[1] / "log.npz", tmp_path / "study" / name / "log.npz")
    (tmp_path / "study" / "results.csv").write_text("label\n")
    paths = cli.write_replays(tmp_path / "study")
    assert paths == [tmp_path / "study" / n / replay.REPLAY_NAME for n in ("a", "b")]
    assert all(p.stat().st_size > 0 for p in paths)


def test_spawn_opens_the_viewer_on_the_written_file(run, tmp_path, monkeypatch, capsys):
    import sys
    calls = []

    class Viewer:  # one that keeps running past replay.VIEWER_START_S
        def __init__(self, argv, **kwargs):
            calls.append(argv)

        def wait(self, timeout=None):
            raise replay.subprocess.TimeoutExpired("rerun", timeout)
    monkeypatch.setattr(replay.subprocess, "Popen", Viewer)
    out = tmp_path / "r.rrd"
    assert cli.main(["replay", str(run[1]), "--out", str(out), "--spawn"]) == 0
    assert calls == [[sys.executable, "-m", "rerun", str(out)]]
