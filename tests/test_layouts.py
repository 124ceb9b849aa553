import math

import pytest

from soda_bench.envs.config import ROBOT_RADIUS
from soda_bench.envs.layouts import Layout, builtin_layouts, parse_layout
from soda_bench.envs.loading import load_layout
from soda_bench.envs.registration import ENV_IDS

TMAZE = """\
name: t
cell_size: 1.0
start: 1.0 5.0 0
goal: 5.0 0.5
grid:
..........
..........
####..####
####..####
####..####
####..####
"""


def test_shipped_layouts_parse_and_have_ids():
    names = builtin_layouts()
    assert {"tmaze", "plus", "l", "loop", "corridor"} <= set(names)
    for name in names:
        lay = load_layout(name)
        assert isinstance(lay, Layout) and lay.name == name
        assert name in ENV_IDS, f"shipped layout {name} has no Gymnasium id"


def test_tmaze_is_the_spec_geometry():
    lay = load_layout("tmaze")
    assert (lay.width, lay.height) == (10.0, 6.0)
    assert lay.start == (1.0, 5.0, 0.0)
    assert lay.goal == (5.0, 0.5) and lay.goal_radius == 0.5
    assert lay.free_area() == pytest.approx(10 * 2 + 2 * 4)
    # Free space: the upper hallway and the stem, nothing else.
    assert lay.clearance(5.0, 2.0) == pytest.approx(1.0)
    assert lay.clearance(2.0, 2.0) == -1.0
    assert lay.clearance(4.5, 4.5) == pytest.approx(math.sqrt(0.5))  # the junction's corner


def test_wall_boxes_cover_walls_and_never_enter_free_cells():
    for name in builtin_layouts():
        lay = load_layout(name)
        rects = lay.wall_rects(0.25)
        for r, c in lay.free_cells():
            cell = lay.cell_rect(r, c)
            for q in rects:
                overlap_x = min(q.x1, cell.x1) - max(q.x0, cell.x0)
                overlap_y = min(q.y1, cell.y1) - max(q.y0, cell.y0)
                assert overlap_x <= 1e-12 or overlap_y <= 1e-12, (name, r, c, q)
        wall_area = sum((q.x1 - q.x0) * (q.y1 - q.y0) for q in rects)
        frame = 2 * 0.25 * (lay.width + lay.height) + 4 * 0.25**2
        assert wall_area == pytest.approx(lay.width * lay.height - lay.free_area() + frame)


def test_user_layout_string_with_markers():
    lay = load_layout("#####\n#S.G#\n#####\n")
    assert lay.start == (1.5, 1.5, 0.0)
    assert lay.goal == (3.5, 1.5)
    again = parse_layout(lay.to_text())
    assert again == lay


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("start: 1 1\ngoal: 2 1\ngrid:\n....\n...\n", "ragged row '...' has 3 cells, expected 4"),
        ("start: 1 1\ngoal: 2 1\ngrid:\n....\n..x.\n", "line 5 column 3: unknown character 'x'"),
        ("start: 1 1\ngoal: 2 1\ngrid:\n####\n####\n", "no free cell"),
        ("start: 0.5 0.5\ngoal: 3.5 0.5\ngrid:\n....\n#...\n", "start (0.5, 0.5) is inside a wall"),
        ("start: 0.1 1.5\ngoal: 3.5 0.5\ngrid:\n....\n....\n", "closer than the robot radius"),
        ("start: 0.5 1.5\ngoal: 0.5 0.5\ngrid:\n....\n#...\n", "goal (0.5, 0.5) is inside a wall"),
        ("start: 0.5 0.5\ngoal: 3.5 0.5\ngrid:\n.#..\n.#..\n", "goal (3.5, 0.5) is unreachable"),
        ("start: 0.5 0.5\ngoal: 9 0.5\ngrid:\n....\n", "outside the grid"),
        ("cell_size: 0.3\ngrid:\nS..G\n", "cell_size 0.3 must exceed the robot's diameter"),
        ("colour: red\ngrid:\nS..G\n", "unknown header key 'colour'"),
        ("start: 1 x\ngrid:\n...G\n", "start must be numbers"),
        ("grid:\n....\n", "no start"),
        ("grid:\nS...\n", "no goal"),
        ("grid:\nSS.G\n", "2 'S' cells"),
        ("goal_radius: 0\ngrid:\nS..G\n", "goal_radius must be > 0"),
    ],
)
def test_malformed_layouts_say_what_and_where(text, message):
    with pytest.raises(ValueError) as err:
        parse_layout(text, robot_radius=ROBOT_RADIUS)
    assert message in str(err.value)


def test_unknown_layout_name_lists_the_shipped_ones():
    with pytest.raises(ValueError, match="tmaze"):
        load_layout("no_such_maze")


def test_layout_file_path(tmp_path):
    path = tmp_path / "mine.txt"
    path.write_text(TMAZE)
    lay = load_layout(path)
    assert lay.name == "t" and lay.start[2] == 0.0
    assert load_layout(str(path)) == lay


def test_heading_in_degrees():
    lay = load_layout("loop")
    assert lay.start[2] == pytest.approx(math.pi / 2)


def test_relative_paths_are_files_not_grids(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.txt").write_text(TMAZE)
    sub = tmp_path / "sub"
    sub.mkdir()
    assert load_layout("./mine.txt").name == "t"
    monkeypatch.chdir(sub)
    assert load_layout("../mine.txt").name == "t"
    assert load_layout("S..G").goal == (3.5, 0.5)  # a one-line grid is still a grid


def test_coverage_bins_count_only_the_start_region():
    lay = load_layout("name: two\ngrid:\nS.G#..\n")
    bins = lay.reachable_bins(robot_radius=0.2, bin_size=0.1)
    assert bins and max(i for i, _ in bins) < 30  # nothing beyond the wall at x = 3


def test_the_start_region_is_the_cells_connected_to_the_start():
    lay = load_layout("name: two\ngrid:\nS.G#..\n")
    assert lay.start_region == {(0, 0), (0, 1), (0, 2)}
    assert lay.start_region_bounds == (0.0, 0.0, 3.0, 1.0)
    tmaze = load_layout("tmaze")
    assert len(tmaze.start_region) == len(tmaze.free_cells()) == 28
    assert tmaze.start_region_bounds == (0.0, 0.0, 10.0, 6.0)


def test_layouts_success_tolerance_is_the_configs():
    from soda_bench.envs import config, layouts

    assert layouts._SUCCESS_TOL == config.SUCCESS_TOL


def test_big_maze_mjcf_compiles_on_its_own_and_any_name_is_safe_xml():
    import mujoco

    from soda_bench.envs.mjcf import build_mjcf, compile_model, top_camera_fovy

    text = "name: <big> & \x01 wide\ngrid:\nS" + "." * 250 + "G\n"
    lay = parse_layout(text)
    model = mujoco.MjModel.from_xml_string(build_mjcf(lay))  # the MJCF alone: fovy capped
    assert model.names.startswith(b"soda__big______wide\x00")
    top = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "top")
    assert model.cam_fovy[top] < 180
    fitted = compile_model(lay)
    assert top_camera_fovy(lay) > 180
    assert fitted.cam_fovy[top] == pytest.approx(top_camera_fovy(lay))
    assert compile_model(load_layout("tmaze")).cam_fovy[top] == pytest.approx(
        mujoco.MjModel.from_xml_string(build_mjcf(load_layout("tmaze"))).cam_fovy[top]
    )  # the shipped mazes' camera is the MJCF's
