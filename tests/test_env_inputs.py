"""Bad inputs on the env side (issue 9): each is refused with a ConfigError whose one-line
message names the bad value and says what is allowed, or it is a documented acceptance
(docs/environment.md, "Inputs"). Never a bare numpy, MuJoCo or KeyError message, never a
silent acceptance."""

import math
import re
import string

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from soda_bench import dmc
from soda_bench.envs import core
from soda_bench.envs.config import CONFIG_FIELDS, MazeConfig
from soda_bench.envs.core import MazeSim, sample_start
from soda_bench.envs.gym_env import MazeEnv
from soda_bench.envs.layouts import Layout, describe, parse_layout
from soda_bench.envs.loading import load_layout
from soda_bench.envs.scan_env import ScanEnv
from soda_bench.envs.vector_env import MazeVectorEnv
from soda_bench.errors import ConfigError
from soda_bench.video import record_episode, write_mp4
from soda_bench.wrappers import SodaOptionsEnv

TMAZE = "soda_bench/TMaze-v0"
PROPERTY = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def refused(call, *patterns: str) -> str:
    """``call()`` raises a one-line ConfigError matching every regex in ``patterns``."""
    with pytest.raises(ConfigError) as err:
        call()
    message = str(err.value)
    assert "\n" not in message and "Traceback" not in message, message
    for pattern in patterns:
        assert re.search(pattern, message), (pattern, message)
    return message


# ------------------------------------------------------------------------ MazeConfig fields
NOT_ALLOWED = "is not allowed; use"
CONFIG_CASES = [
    ({"dynamics": "fast"}, r"dynamics='fast' is not allowed; use one of \('kinematic'"),
    ({"dynamics": 1}, r"dynamics=1 is not allowed; use one of"),
    ({"dynamics": None}, r"dynamics=None is not allowed"),
    ({"dynamics": ["kinematic"]}, r"dynamics=\['kinematic'\] is not allowed"),
    ({"dynamics": b"physics"}, r"dynamics=b'physics' is not allowed"),
    ({"action_type": "box"}, r"action_type='box' is not allowed; use one of \('discrete'"),
    ({"action_type": 0}, r"action_type=0 is not allowed"),
    ({"start_position_noise": -1}, r"start_position_noise=-1 is not allowed; use a finite"),
    ({"start_position_noise": math.nan}, r"start_position_noise=nan is not allowed"),
    ({"start_position_noise": math.inf}, r"start_position_noise=inf is not allowed"),
    ({"start_position_noise": "0.1"}, r"start_position_noise='0.1' is not allowed"),
    ({"start_position_noise": True}, r"start_position_noise=True is not allowed"),
    ({"start_position_noise": None}, r"start_position_noise=None is not allowed"),
    ({"start_position_noise": [0.1]}, r"start_position_noise=\[0.1\] is not allowed"),
    ({"start_position_noise": 1j}, r"start_position_noise=1j is not allowed"),
    ({"start_heading_noise": -0.5}, r"start_heading_noise=-0.5 is not allowed; use a number in"),
    ({"start_heading_noise": False}, r"start_heading_noise=False is not allowed"),
    (
        {"start_heading_noise": 4.0},
        r"start_heading_noise=4.0 is not allowed; use a number in \[0, pi",
    ),
    ({"start_heading_noise": 2.0**70}, r"start_heading_noise=1.18.*e\+21 is not allowed"),
    ({"start_heading_noise": np.array([0.1, 0.2])}, r"start_heading_noise=array\(\[0.1, 0.2"),
    ({"step_reward": True}, r"step_reward=True is not allowed; use a finite number"),
    ({"step_reward": math.nan}, r"step_reward=nan is not allowed"),
    ({"step_reward": "-1"}, r"step_reward='-1' is not allowed"),
    ({"step_reward": None}, r"step_reward=None is not allowed"),
    ({"collision_reward": False}, r"collision_reward=False is not allowed"),
    ({"collision_reward": -math.inf}, r"collision_reward=-inf is not allowed"),
    ({"goal_reward": np.bool_(True)}, r"goal_reward=.*True.* is not allowed"),
    ({"goal_reward": "zero"}, r"goal_reward='zero' is not allowed"),
    ({"physics_substeps": 0}, r"physics_substeps=0 is not allowed; use an integer in 1\.\.1000"),
    ({"physics_substeps": 10**9}, r"physics_substeps=1000000000 is not allowed"),
    ({"physics_substeps": -3}, r"physics_substeps=-3 is not allowed"),
    ({"physics_substeps": 2.5}, r"physics_substeps=2.5 is not allowed"),
    ({"physics_substeps": 20.0}, r"physics_substeps=20.0 is not allowed"),
    ({"physics_substeps": True}, r"physics_substeps=True is not allowed"),
    ({"physics_substeps": "20"}, r"physics_substeps='20' is not allowed"),
    ({"scan": "raytrace"}, r"scan='raytrace' is not allowed; use one of \('analytic', 'mujoco'\)"),
    ({"scan": True}, r"scan=True is not allowed"),
    ({"physics_drive": "belt", "dynamics": "physics"}, r"physics_drive='belt' is not allowed; use"),
    ({"physics_drive": "geared"}, r"physics_drive='geared' is not allowed with dynamics='kin"),
    ({"layout": 123}, r"layout=123 is not allowed; use a shipped layout name \(corridor"),
    ({"layout": None}, r"layout=None is not allowed"),
    ({"layout": ["tmaze"]}, r"layout=\['tmaze'\] is not allowed"),
    ({"layout": b"tmaze"}, r"layout=b'tmaze' is not allowed"),
    ({"layout": "no_such_maze"}, r"unknown layout 'no_such_maze': not a shipped layout \(corr"),
    ({"layout": ""}, r"unknown layout '': not a shipped layout"),
    ({"layout": "x" * 5000}, r"unknown layout 'xxxx.*\.\.\.: not a shipped"),
]


@pytest.mark.parametrize(("kwargs", "pattern"), CONFIG_CASES, ids=range(len(CONFIG_CASES)))
def test_bad_maze_config_fields(kwargs, pattern):
    refused(lambda: MazeConfig(**kwargs), pattern)


def test_numbers_are_accepted_from_numpy_and_normalised():
    # Documented acceptance: numpy numbers are numbers (stored as Python floats and ints).
    cfg = MazeConfig(
        start_position_noise=np.float32(0.25), step_reward=np.int64(-2), physics_substeps=np.int8(5)
    )
    assert cfg.start_position_noise == 0.25 and type(cfg.step_reward) is float
    assert cfg.physics_substeps == 5 and type(cfg.physics_substeps) is int


# ------------------------------------------------------------------------ layouts as strings
LAYOUT_CASES = [
    ("start: 1 1\ngoal: 2 1\ngrid:\n....\n...\n", r"<string> line 5: ragged row '...' has 3"),
    ("grid:\nS..G\n..x.\n", r"line 3 column 3: unknown character 'x'; allowed: '.' free"),
    ("grid:\nS\t.G\n", r"line 2 column 2: unknown character '\\t'"),
    ("grid:\n####\n####\n", r"the grid has no free cell"),
    ("start: 0.5 0.5\ngoal: 3.5 0.5\ngrid:\n....\n#...\n", r"start \(0.5, 0.5\) is inside a wall"),
    ("start: 0.1 1.5\ngoal: 3.5 0.5\ngrid:\n....\n....\n", r"closer than the robot radius"),
    ("start: 1e300 1e300\ngrid:\n...G\n", r"start \(1e\+300, 1e\+300\) is inside a wall"),
    ("start: 0.5 1.5\ngoal: 0.5 0.5\ngrid:\n....\n#...\n", r"goal \(0.5, 0.5\) is inside a wall"),
    ("start: 0.5 0.5\ngoal: 3.5 0.5\ngrid:\n.#..\n.#..\n", r"goal \(3.5, 0.5\) is unreachable"),
    ("start: 0.5 0.5\ngoal: 9 0.5\ngrid:\n....\n", r"outside the grid"),
    ("cell_size: 0.3\ngrid:\nS..G\n", r"cell_size 0.3 must exceed the robot's diameter 0.4"),
    ("cell_size: -1\ngrid:\nS..G\n", r"cell_size -1.0 must exceed"),
    ("cell_size: 1e200\ngrid:\nS..G\n", r"each side may be at most 1e\+10 m \(MuJoCo's largest"),
    ("cell_size: 3e9\ngrid:\nS..G\n", r"the maze would be 1.2e\+10 m x 3e\+09 m"),
    ("cell_size: inf\ngrid:\nS..G\n", r"cell_size takes 1 finite numbers, got 'inf'"),
    ("cell_size: 1 2\ngrid:\nS..G\n", r"cell_size takes 1 finite numbers, got '1 2'"),
    ("cell_size: big\ngrid:\nS..G\n", r"line 1: cell_size must be numbers, got 'big'"),
    ("colour: red\ngrid:\nS..G\n", r"line 1: unknown header key 'colour'; allowed: name, cell"),
    ("start: 1 x\ngrid:\n...G\n", r"start must be numbers, got '1 x'"),
    ("start: 1\ngrid:\n...G\n", r"start takes 2 or 3 finite numbers, got '1'"),
    ("start: 1 2 3 4\ngrid:\n...G\n", r"start takes 2 or 3 finite numbers"),
    ("start: nan 0.5\ngrid:\n...G\n", r"start takes 2 or 3 finite numbers, got 'nan 0.5'"),
    ("goal: 1\ngrid:\nS...\n", r"goal takes 2 finite numbers"),
    ("grid:\n....\n", r"no start: add 'start: x y \[heading_deg\]' or an 'S' cell"),
    ("grid:\nS...\n", r"no goal: add 'goal: x y' or a 'G' cell"),
    ("grid:\nSS.G\n", r"the grid has 2 'S' cells; at most one"),
    ("grid:\nS.GG\n", r"the grid has 2 'G' cells; at most one"),
    ("start: 0.5 0.5\ngrid:\nS..G\n", r"give the start either as 'S' in the grid or as 'start:'"),
    ("goal: 3.5 0.5\ngrid:\nS..G\n", r"give the goal either as 'G'"),
    ("goal_radius: 0\ngrid:\nS..G\n", r"goal_radius must be > 0, got 0"),
    ("goal_radius: -2\ngrid:\nS..G\n", r"goal_radius must be > 0, got -2"),
    ("goal_radius: 3\ngrid:\nS..G\n", r"goal_radius 3 puts the start \(0.5, 0.5\) inside the goal"),
    ("goal_radius: 1e300\ngrid:\nS..G\n", r"use a goal_radius < 3 m"),
    ("cell_size: 0.45\ngrid:\nSG\n", r"goal_radius 0.5 puts the start .* inside the goal"),
    ("start: 1 1\nstart: 2 1\ngrid:\n...G\n", r"line 2: duplicate header key 'start' \(first on"),
    ("name: a\nname: b\ngrid:\nS..G\n", r"duplicate header key 'name'.*give each key once"),
    ("goal_radius: 0.4\ngoal_radius: 0.3\ngrid:\nS..G\n", r"duplicate header key 'goal_radius'"),
    ("grid:\n", r"<string>: the layout has no grid rows"),
    ("name: x\n# only a comment\n", r"the layout has no grid rows"),
    ("grid:\nS..G\nname: late\n", r"line 3: ragged row 'name: late'"),
    ("grid:\nS..G\n....\ngrid:\n", r"ragged row 'grid:'"),
]


@pytest.mark.parametrize(("text", "pattern"), LAYOUT_CASES, ids=range(len(LAYOUT_CASES)))
def test_bad_layout_strings(text, pattern):
    refused(lambda: load_layout(text), pattern)
    refused(lambda: MazeConfig(layout=text), pattern)  # the same message through the config


def test_layout_acceptances():
    # Documented: headings modulo 360 degrees, comments, bare grids, one-line grids, CR lines.
    assert load_layout("start: 0.5 0.5 450\ngoal: 3.5 0.5\ngrid:\n....\n").start[2] == (
        pytest.approx(math.pi / 2)
    )
    lay = load_layout("start: 0.5 0.5 1e300\ngoal: 3.5 0.5\ngrid:\n....\n")
    assert abs(lay.start[2]) < 2 * math.pi  # a huge heading keeps its 9 deg turns
    assert load_layout("# a comment\nname: c # trailing\ngrid:\nS..G\n").name == "c"
    assert load_layout("S..G").goal == (3.5, 0.5)
    assert load_layout("grid:\rS..G\r").start == (0.5, 0.5, 0.0)
    big = "\n".join(["S" + "." * 199] + ["." * 200] * 198 + ["." * 199 + "G"])
    assert load_layout(big).n_cols == 200  # big mazes build (their camera is fitted)


# ------------------------------------------------------------------------ layout files
FILE_CASES = [
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", r"is not a UTF-8 text file \(byte 0x89 at offset 0\)"),
    (b"grid:\nS..G\n\xff\xfe", r"is not a UTF-8 text file \(byte 0xff at offset 11\)"),
    ("name: caf\u00e9\ngrid:\nS..G\n".encode("latin-1"), r"not a UTF-8 text file \(byte 0xe9"),
    (b"grid:\nS.\x00G\n", r"holds NUL bytes: it is a binary file"),
    (b"", r"the layout has no grid rows"),
    (b"start: 1 1\nstart: 1 1\ngrid:\n...G\n", r"line 2: duplicate header key 'start'"),
    (b"grid:\nS..G\n..#\n", r"line 3: ragged row"),
]


@pytest.mark.parametrize(("data", "pattern"), FILE_CASES, ids=range(len(FILE_CASES)))
@pytest.mark.parametrize("as_path", [True, False], ids=["Path", "str"])
def test_bad_layout_files_are_named(tmp_path, data, pattern, as_path):
    path = tmp_path / "mine.txt"
    path.write_bytes(data)
    spec = path if as_path else str(path)
    message = refused(lambda: load_layout(spec), pattern)
    assert str(path) in message


def test_missing_and_directory_layout_files_are_named(tmp_path):
    refused(lambda: load_layout(tmp_path / "nope.txt"), r"layout file '.*nope.txt' does not exist")
    refused(lambda: load_layout(tmp_path), r"layout file '.*' is a directory")
    refused(lambda: load_layout("a\x00b"), r"unknown layout 'a\\x00b'")  # not a path either


# ------------------------------------------------------------------------ Layout objects
def _layout(**changes):
    base = dict(
        name="obj", grid=("....",), cell_size=1.0, start=(0.5, 0.5, 0.0), goal=(3.5, 0.5),
        goal_radius=0.5,
    )  # fmt: skip
    base.update(changes)
    return Layout(**base)


LAYOUT_OBJECT_CASES = [
    ({"grid": ("S..G",)}, r"Layout 'obj' is malformed: a Layout holds"),
    ({"grid": ["...."]}, r"Layout 'obj' is malformed"),
    ({"grid": ()}, r"Layout 'obj' is malformed"),
    ({"start": (0.5, 0.5)}, r"Layout 'obj' is malformed"),
    ({"cell_size": "1"}, r"Layout 'obj' is malformed"),
    ({"name": "two\nlines"}, r"Layout 'two\\nlines' is malformed"),
    ({"start": (0.1, 0.5, 0.0)}, r"Layout 'obj': start \(0.1, 0.5\) is inside a wall or closer"),
    ({"goal_radius": 4.0}, r"Layout 'obj': goal_radius 4 puts the start"),
    ({"grid": ("....", "...")}, r"Layout 'obj' line 8: ragged row"),
]


@pytest.mark.parametrize(("changes", "pattern"), LAYOUT_OBJECT_CASES)
def test_bad_layout_objects(changes, pattern):
    refused(lambda: MazeConfig(layout=_layout(**changes)), pattern)


def test_a_valid_layout_object_is_used_as_is():
    lay = _layout(goal=(np.float64(3.5), 0.5))  # numpy numbers are numbers
    assert MazeConfig(layout=lay).maze is lay


# ------------------------------------------------------------------------ the Gymnasium env
GYM_CASES = [
    ({"render_mode": "human"}, r"render_mode='human' is not allowed; use None or 'rgb_array'"),
    ({"render_mode": 1}, r"render_mode=1 is not allowed"),
    ({"render_mode": ["rgb_array"]}, r"render_mode=\['rgb_array'\] is not allowed"),
    ({"render_beams": "no"}, r"render_beams='no' is not allowed; use True or False"),
    ({"render_beams": 1}, r"render_beams=1 is not allowed"),
    ({"render_beams": None}, r"render_beams=None is not allowed"),
    ({"render_size": "big"}, r"render_size='big' is not allowed; use a \(height, width\) pair"),
    ({"render_size": 0}, r"render_size=0 is not allowed"),
    ({"render_size": (0, 640)}, r"render_size=\(0, 640\) is not allowed.*height in 16\.\.1280"),
    ({"render_size": (480, 10**6)}, r"render_size=\(480, 1000000\).*width in 16\.\.1280"),
    ({"render_size": (480,)}, r"render_size=\(480,\) is not allowed"),
    ({"render_size": (480, 640, 3)}, r"render_size=\(480, 640, 3\) is not allowed"),
    ({"render_size": (480.0, 640)}, r"render_size=\(480.0, 640\) is not allowed"),
    ({"render_size": (True, 640)}, r"render_size=\(True, 640\) is not allowed"),
    ({"render_size": None}, r"render_size=None is not allowed"),
    ({"no_such_option": 1}, r"MazeEnv got an unknown option 'no_such_option'; allowed: render_"),
    ({"start_position": 1}, r"unknown option 'start_position'; allowed:.*start_position_noise"),
    ({"step_reward": True}, r"step_reward=True is not allowed"),
    ({"dynamics": "fast"}, r"dynamics='fast' is not allowed"),
    ({"layout": 5}, r"layout=5 is not allowed"),
]


@pytest.mark.parametrize(("kwargs", "pattern"), GYM_CASES, ids=range(len(GYM_CASES)))
def test_bad_gym_make_kwargs(kwargs, pattern):
    refused(lambda: MazeEnv(**kwargs), pattern)
    # gymnasium.make reads render_mode itself before the env does: 'human' gets Gymnasium's
    # HumanRendering wrapper over 'rgb_array', a non-string fails inside Gymnasium.
    if "render_mode" not in kwargs:
        refused(lambda: gym.make(TMAZE, **kwargs), pattern)


def test_gym_acceptances():
    # Documented: max_episode_steps=-1 is Gymnasium's "no TimeLimit"; numpy sizes and bools.
    env = gym.make(TMAZE, max_episode_steps=-1)
    assert env.spec.max_episode_steps is None
    env = MazeEnv(render_size=np.array([64, 96]), render_beams=np.bool_(False))
    assert env.render_size == (64, 96) and env.render_beams is False


RESET_CASES = [
    ({"seed": -1}, r"seed=-1 is not allowed; use None or an integer >= 0"),
    ({"seed": 1.5}, r"seed=1.5 is not allowed"),
    ({"seed": "abc"}, r"seed='abc' is not allowed"),
    ({"seed": True}, r"seed=True is not allowed"),
    ({"seed": [1, 2]}, r"seed=\[1, 2\] is not allowed"),
    ({"options": {"x": 1}}, r"reset option 'x' is not allowed; MazeEnv.reset takes no options"),
    ({"options": [1]}, r"options=\[1\] is not allowed; use None"),
]


@pytest.mark.parametrize(("kwargs", "pattern"), RESET_CASES, ids=range(len(RESET_CASES)))
def test_bad_reset_arguments(kwargs, pattern):
    refused(lambda: gym.make(TMAZE).reset(**kwargs), pattern)


def test_reset_acceptances():
    env = MazeEnv(start_position_noise=0.3)
    a = env.reset(seed=np.int64(3))[1]["pose"]
    b = env.reset(seed=3, options={})[1]["pose"]  # numpy seeds, empty options
    assert np.array_equal(a, b)
    env.reset(options={"reset_mask": np.ones(1, bool)})  # what SyncVectorEnv forwards


# ------------------------------------------------------------------------ actions
DISCRETE_ACTIONS = [
    4, -1, 1.5, 0.0, "0", None, True, False, [0], (0,), 2**70, 1j, object(), np.float64(0),
    np.array(0.0), np.array([0, 1]), np.array([[0]]), np.array([True]), {"a": 0},
]  # fmt: skip
CONTINUOUS_ACTIONS = [
    [2, 0], [0, -1.5], [math.nan, 0], [0, math.inf], "ab", ["0.5", "0.1"], [True, False], 0, 0.5,
    [0, 0, 0], [0], None, np.zeros((2, 2)), [[0, 0]], {"a": 1}, [1j, 0], [object(), 0],
    np.array(["a", "b"]), [[0], [0, 1]],
]  # fmt: skip


def case_id(value: object) -> str:
    """A case's name, the same in every process (pytest-xdist's workers must collect the
    same ids): an object's address left out."""
    return re.sub(r" at 0x[0-9a-f]+", "", describe(value))


@pytest.mark.parametrize("action", DISCRETE_ACTIONS, ids=[case_id(a) for a in DISCRETE_ACTIONS])
def test_bad_discrete_actions(action):
    env = gym.make(TMAZE).unwrapped
    env.reset(seed=0)
    before = env.sim.pose
    refused(lambda: env.step(action), r"^action .* is not allowed: discrete actions are the int")
    assert env.sim.pose == before  # nothing moved


@pytest.mark.parametrize("action", CONTINUOUS_ACTIONS, ids=[case_id(a) for a in CONTINUOUS_ACTIONS])
def test_bad_continuous_actions(action):
    env = gym.make(TMAZE, action_type="continuous").unwrapped
    env.reset(seed=0)
    refused(lambda: env.step(action), r"^action .* is not allowed: continuous actions are 2")


def test_action_acceptances():
    env = MazeEnv()
    env.reset(seed=0)
    for a in (np.int64(2), np.uint8(3), np.array(0), np.array([1])):
        env.step(a)
    cont = MazeEnv(action_type="continuous")
    cont.reset(seed=0)
    for a in ((0.5, -0.3), np.array([1, -1], dtype=np.float32), [1, 0]):
        cont.step(a)


def test_a_beam_along_an_axis_casts_as_mujocos_ray():
    # A turn of 4.5 deg puts beam 175 at exactly 90 deg: its 1/dx is infinite (numba's
    # default error model used to raise ZeroDivisionError there).
    ranges = {}
    for scan in ("analytic", "mujoco"):
        env = MazeEnv(action_type="continuous", scan=scan)
        env.reset(seed=0)
        ranges[scan] = env.step((0.0, 0.5))[0]
    assert np.array_equal(ranges["analytic"], ranges["mujoco"])


def test_stepping_after_the_goal_needs_a_reset():
    # Decision (docs/environment.md): the episode is over; Gymnasium's ResetNeeded, not a
    # silent continuation. A SyncVectorEnv never steps a terminated sub-env (next-step
    # autoreset), so it runs on.
    env = MazeEnv(layout="short")
    env.reset(seed=0)
    assert any(env.step(0)[2] for _ in range(20))  # the goal is 10 steps ahead
    with pytest.raises(gym.error.ResetNeeded, match="after the episode terminated"):
        env.step(0)
    env.reset()
    env.step(0)
    vec = gym.make_vec("soda_bench/ShortCorridor-v0", num_envs=2, vectorization_mode="sync")
    vec.reset(seed=0)
    terminated = [vec.step(np.array([0, 0]))[2].any() for _ in range(200)]
    assert sum(terminated) >= 2  # episodes ended and the next ones ran


# ------------------------------------------------------------------------ dm-control
DMC_CASES = [
    ({"domain_name": "maze"}, r"unknown domain 'maze'; available: \['corridor'"),
    ({"domain_name": ["tmaze"]}, r"unknown domain \['tmaze'\]"),
    ({"domain_name": None}, r"unknown domain None"),
    ({"task_name": "run"}, r"unknown task 'run' for domain 'tmaze'; available: \['navigate'\]"),
    ({"task_name": 3}, r"unknown task 3"),
    ({"task_kwargs": [("random", 0)]}, r"task_kwargs=\[\('random', 0\)\] is not allowed; use"),
    ({"task_kwargs": "random=0"}, r"task_kwargs='random=0' is not allowed"),
    ({"task_kwargs": {"random": "abc"}}, r"random='abc' is not allowed; use None, an integer"),
    ({"task_kwargs": {"random": -1}}, r"random=-1 is not allowed.*0\.\.2\*\*32-1"),
    ({"task_kwargs": {"random": 2**32}}, r"random=4294967296 is not allowed"),
    ({"task_kwargs": {"random": 1.5}}, r"random=1.5 is not allowed"),
    ({"task_kwargs": {"random": True}}, r"random=True is not allowed"),
    ({"task_kwargs": {"layout": "plus"}}, r"task_kwargs may not set layout: the domain names it"),
    ({"task_kwargs": {"no_such": 1}}, r"task_kwargs got an unknown option 'no_such'; allowed: ra"),
    ({"task_kwargs": {"dynamics": "x"}}, r"dynamics='x' is not allowed"),
    ({"task_kwargs": {"step_reward": True}}, r"step_reward=True is not allowed"),
    ({"task_kwargs": {"environment_kwargs": {}}}, r"task_kwargs may not hold environment_kw"),
    ({"environment_kwargs": {"time_limit": -1}}, r"time_limit=-1 is not allowed; use a number"),
    ({"environment_kwargs": {"time_limit": 0}}, r"time_limit=0 is not allowed"),
    ({"environment_kwargs": {"time_limit": math.nan}}, r"time_limit=nan is not allowed"),
    ({"environment_kwargs": {"time_limit": "10"}}, r"time_limit='10' is not allowed"),
    ({"environment_kwargs": {"time_limit": True}}, r"time_limit=True is not allowed"),
    ({"environment_kwargs": {"control_timestep": 0.05}}, r"control_timestep=0.05 .* is 0.1 s"),
    ({"environment_kwargs": {"n_sub_steps": 2}}, r"environment_kwargs key 'n_sub_steps' is not"),
    ({"environment_kwargs": {"foo": 1}}, r"environment_kwargs key 'foo' is not allowed; allowed"),
    ({"environment_kwargs": [("time_limit", 1)]}, r"environment_kwargs=\[\('time_limit', 1\)\]"),
    ({"environment_kwargs": {"flat_observation": "yes"}}, r"flat_observation='yes' is not all"),
]


@pytest.mark.parametrize(("kwargs", "pattern"), DMC_CASES, ids=range(len(DMC_CASES)))
def test_bad_dm_control_arguments(kwargs, pattern):
    refused(
        lambda: dmc.load(**{"domain_name": "tmaze", "task_name": "navigate", **kwargs}), pattern
    )


def test_dm_control_acceptances_and_actions():
    env = dmc.load("tmaze", "navigate", environment_kwargs={"time_limit": math.inf})
    env.reset()
    env = dmc.load("tmaze", "navigate", task_kwargs={"random": np.random.RandomState(0)})
    env.reset()
    for action in (4, 1.5, "0", None, [0, 1]):
        refused(lambda a=action: env.step(a), r"^action .* is not allowed: discrete actions")


# ------------------------------------------------------------------------ the vector env
VECTOR_CASES = [
    ({"num_envs": 0}, r"num_envs=0 is not allowed; use an integer >= 1"),
    ({"num_envs": -1}, r"num_envs=-1 is not allowed"),
    ({"num_envs": 2.5}, r"num_envs=2.5 is not allowed"),
    ({"num_envs": True}, r"num_envs=True is not allowed"),
    ({"num_envs": "2"}, r"num_envs='2' is not allowed"),
    ({"num_envs": 10**15}, r"num_envs=1000000000000000 is not allowed: .* do not fit in memory"),
    ({"max_episode_steps": 0}, r"max_episode_steps=0 is not allowed; use an integer >= 1, -1"),
    ({"max_episode_steps": -2}, r"max_episode_steps=-2 is not allowed"),
    ({"max_episode_steps": 1.5}, r"max_episode_steps=1.5 is not allowed"),
    ({"max_episode_steps": True}, r"max_episode_steps=True is not allowed"),
    ({"max_episode_steps": "10"}, r"max_episode_steps='10' is not allowed"),
    ({"copy": "no"}, r"copy='no' is not allowed; use True or False"),
    ({"copy": 1}, r"copy=1 is not allowed"),
    ({"dynamics": "physics"}, r"dynamics='physics' is not supported .*vectorization_mode='sync'"),
    ({"action_type": "continuous"}, r"action_type='continuous' is not supported"),
    ({"scan": "mujoco"}, r"scan='mujoco' is not supported"),
    ({"render_mode": "rgb_array"}, r"render_mode='rgb_array' is not supported"),
    ({"render_size": (64, 64)}, r"does not take render_size .*vectorization_mode='sync'"),
    ({"no_such": 1}, r"MazeVectorEnv got an unknown option 'no_such'; allowed: num_envs"),
    ({"layout": 3.0}, r"layout=3.0 is not allowed"),
    ({"start_position_noise": -1}, r"start_position_noise=-1 is not allowed"),
]


@pytest.mark.parametrize(("kwargs", "pattern"), VECTOR_CASES, ids=range(len(VECTOR_CASES)))
def test_bad_vector_env_kwargs(kwargs, pattern):
    refused(lambda: MazeVectorEnv(**{"num_envs": 2, **kwargs}), pattern)


VECTOR_RESET_CASES = [
    ({"seed": -1}, r"seed=-1 is not allowed; use None, an integer >= 0 or a list of 2"),
    ({"seed": "a"}, r"seed='a' is not allowed"),
    ({"seed": 1.5}, r"seed=1.5 is not allowed"),
    ({"seed": [0]}, r"seed=\[0\] is not allowed: a list of seeds has one per sub-env, num_envs=2"),
    ({"seed": [0, -1]}, r"seed=\[0, -1\] is not allowed"),
    ({"options": {"reset_mask": [True, False]}}, r"options\['reset_mask'\]=\[True, False\] is not"),
    ({"options": {"reset_mask": np.ones(3, bool)}}, r"reset_mask'\]=array.* shape \(2,\)"),
    ({"options": {"reset_mask": np.ones(2, int)}}, r"use a numpy bool array of shape"),
    ({"options": {"reset_mask": np.zeros(2, bool)}}, r"with at least one True"),
    ({"options": {"foo": 1}}, r"reset option 'foo' is not allowed; MazeVectorEnv.reset takes on"),
    ({"options": "all"}, r"options='all' is not allowed"),
]


@pytest.mark.parametrize(("kwargs", "pattern"), VECTOR_RESET_CASES)
def test_bad_vector_env_resets(kwargs, pattern):
    refused(lambda: MazeVectorEnv(2).reset(**kwargs), pattern)


VECTOR_ACTIONS = [
    [0, 4], [-1, 0], [0.0, 1.0], [0, 1, 2], 0, "ab", None, np.array([True, False]), [[0, 1]],
    [[0], [0, 1]], np.array([0, 2**40]),
]  # fmt: skip


@pytest.mark.parametrize("actions", VECTOR_ACTIONS, ids=[describe(a) for a in VECTOR_ACTIONS])
def test_bad_vector_env_actions(actions):
    env = MazeVectorEnv(2)
    env.reset(seed=0)
    refused(lambda: env.step(actions), r"^actions? .* (is|are) not allowed")
    assert env.step(np.array([0, 0]))[1].tolist() == [-1.0, -1.0]  # still usable


# ------------------------------------------------------------------------ ScanEnv, MazeSim
@pytest.mark.parametrize(
    ("call", "pattern"),
    [
        (lambda: ScanEnv(max_episode_steps=0), r"max_episode_steps=0 is not allowed; use an int"),
        (lambda: ScanEnv(max_episode_steps=True), r"max_episode_steps=True is not allowed"),
        (lambda: ScanEnv(max_episode_steps=1.5), r"max_episode_steps=1.5 is not allowed"),
        (lambda: ScanEnv("tmaze"), r"config='tmaze' is not allowed; use a MazeConfig or None"),
        (lambda: ScanEnv(MazeConfig(), dynamics="physics"), r"both a MazeConfig and the field"),
        (lambda: ScanEnv(no_such=1), r"ScanEnv got an unknown option 'no_such'"),
        (lambda: ScanEnv().reset(seed=-3), r"seed=-3 is not allowed"),
        (lambda: MazeSim("tmaze"), r"config='tmaze' is not allowed; use a MazeConfig"),
    ],
)
def test_bad_scan_env_and_sim_arguments(call, pattern):
    refused(call, pattern)


def test_no_possible_start_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(core, "_START_TRIES", 50)
    cfg = MazeConfig(start_position_noise=0.5)
    refused(
        lambda: sample_start(cfg, np.random.default_rng(0), lambda x, y, th: True),
        r"start_position_noise=0.5: no start pose clear of the walls.* in 50 draws; use a small",
    )


# ------------------------------------------------------------------------ wrappers and video
@pytest.fixture(scope="module")
def prototypes():
    return np.random.default_rng(0).uniform(500, 8000, size=(6, 180))


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"observation": "pixels"}, r"observation='pixels' is not allowed; use one of"),
        ({"observation": None}, r"observation=None is not allowed"),
        ({"gamma": 2.0}, r"gamma=2.0 is not allowed; use a number in \[0, 1\]"),
        ({"gamma": math.nan}, r"gamma=nan is not allowed"),
        ({"gamma": True}, r"gamma=True is not allowed"),
        ({"options": {"tf_max_steps": 3}}, r"options=\{'tf_max_steps': 3\} is not allowed"),
        ({"gng": np.zeros((3, 10))}, r"prototypes have 10 beams, the sensor has 180"),
        ({"gng": [[1, 2], [3]]}, r"prototypes must be a finite \(n, D\) array"),
        ({"env": "tmaze"}, r"env='tmaze' is not allowed; use a Gymnasium maze env"),
        ({"env": "continuous"}, r"env with action space Box.* is not allowed: the options step"),
    ],
)
def test_bad_options_env_arguments(prototypes, kwargs, pattern):
    kwargs = dict(kwargs)
    env = kwargs.pop("env", None)
    if env is None:
        env = gym.make(TMAZE, max_episode_steps=100)
    elif env == "continuous":
        env = gym.make(TMAZE, action_type="continuous")
    gng = kwargs.pop("gng", prototypes)
    refused(lambda: SodaOptionsEnv(env, gng, **kwargs), pattern)


@pytest.mark.parametrize("action", [4, -1, True, 1.5, "0", None])
def test_bad_option_actions(prototypes, action):
    env = SodaOptionsEnv(gym.make(TMAZE, max_episode_steps=100), prototypes)
    env.reset(seed=0)
    refused(lambda: env.step(action), r"^action .* is not allowed: options are the integers 0..3")


FRAME = np.zeros((16, 16, 3), np.uint8)


@pytest.mark.parametrize(
    ("call", "pattern"),
    [
        (lambda out: write_mp4([], out), r"frames=\[\] is not allowed: no frames to write"),
        (lambda out: write_mp4(None, out), r"frames=None is not allowed"),
        (lambda out: write_mp4([FRAME, FRAME[:8]], out), r"frame 1 \(ndarray, shape \(8, 16, 3"),
        (lambda out: write_mp4([FRAME.astype(float)], out), r"frame 0 .* uint8 RGB array"),
        (lambda out: write_mp4([FRAME[..., 0]], out), r"frame 0 \(ndarray, shape \(16, 16\)\)"),
        (lambda out: write_mp4(["img"], out), r"frame 0 \(str, shape None\) is not allowed"),
        (lambda out: write_mp4([FRAME], out, fps=0), r"fps=0 is not allowed; use a number > 0"),
        (lambda out: write_mp4([FRAME], out, fps="10"), r"fps='10' is not allowed"),
        (lambda out: write_mp4([FRAME], out, fps=math.nan), r"fps=nan is not allowed"),
    ],
)
def test_bad_video_arguments(tmp_path, call, pattern):
    out = tmp_path / "v.mp4"
    refused(lambda: call(out), pattern)
    assert not out.exists()


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"render_mode": None}, r"record_episode needs an env made with render_mode='rgb_array'"),
        ({"policy": "random"}, r"policy='random' is not allowed; use a callable"),
        ({"every": 0}, r"every=0 is not allowed; use an integer >= 1"),
        ({"max_steps": -1}, r"max_steps=-1 is not allowed; use None or an integer >= 0"),
        ({"max_steps": 2.5}, r"max_steps=2.5 is not allowed"),
    ],
)
def test_bad_record_episode_arguments(kwargs, pattern):
    kwargs = dict(kwargs)
    env = MazeEnv(render_mode=kwargs.pop("render_mode", "rgb_array"))
    policy = kwargs.pop("policy", lambda obs, info: 0)
    refused(lambda: record_episode(env, policy, **kwargs), pattern)


# ------------------------------------------------------------------------ property tests
LAYOUT_CHARS = st.sampled_from(list(".#SG") * 6 + list("x \t:#"))
HEADER_LINES = st.one_of(
    st.builds(
        lambda k, v: f"{k}: {v}",
        st.sampled_from(["name", "cell_size", "start", "goal", "goal_radius", "colour"]),
        st.one_of(
            st.floats(allow_nan=True, allow_infinity=True).map(repr),
            st.lists(st.floats(-3, 12), min_size=1, max_size=4).map(
                lambda v: " ".join(map(repr, v))
            ),
            st.text(string.printable, max_size=8),
        ),
    ),
    st.just("# a comment"),
    st.just(""),
)


@st.composite
def layout_texts(draw):
    header = draw(st.lists(HEADER_LINES, max_size=4))
    width = draw(st.integers(1, 8))
    rows = draw(
        st.lists(
            st.lists(LAYOUT_CHARS, min_size=width, max_size=width + draw(st.integers(0, 1))),
            min_size=1,
            max_size=6,
        )
    )
    grid = ["".join(r) for r in rows]
    return "\n".join([*header, *(["grid:"] if draw(st.booleans()) else []), *grid])


@PROPERTY
@given(text=layout_texts())
def test_random_layout_texts_parse_or_say_what_is_wrong(text):
    try:
        lay = load_layout(text)
    except ConfigError as err:
        message = str(err)
        assert "\n" not in message, message
        # Layout text is named as <string> (and the line); one line that is no layout at all
        # is an unknown name.
        assert message.startswith(("<string>", "unknown layout ")), message
        return
    # Accepted: a start the robot fits at, a reachable goal it is not already in.
    sx, sy, _ = lay.start
    assert lay.clearance(sx, sy, limit=1.0) > 0.2
    assert lay.cell_of(*lay.goal) in lay.start_region
    assert math.hypot(sx - lay.goal[0], sy - lay.goal[1]) > lay.goal_radius
    env = MazeVectorEnv(1, layout=lay, start_position_noise=5.0)
    env.reset(seed=0)
    env.step(np.array([0]))


JUNK = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**65), 2**65),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=6),
    st.lists(st.integers(0, 3), max_size=3),
    st.sampled_from(["kinematic", "physics", "discrete", "continuous", "analytic", "mujoco"]),
    st.sampled_from(["tmaze", "plus", "corridor", "rgb_array", (32, 48)]),
)
OPTION_NAMES = st.sampled_from([*CONFIG_FIELDS, "render_mode", "render_beams", "render_size", "x"])


@PROPERTY
@given(kwargs=st.dictionaries(OPTION_NAMES, JUNK, max_size=3))
def test_random_env_kwargs_build_or_name_the_bad_one(kwargs):
    try:
        env = MazeEnv(**kwargs)
    except ConfigError as err:
        message = str(err)
        assert "\n" not in message
        named = any(k in message or describe(v) in message for k, v in kwargs.items())
        layout_text = message.startswith("<string>")  # the layout parser names line and column
        assert named or layout_text, message
        return
    env.reset(seed=0)
    env.step(env.action_space.sample())


ACTIONS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=4),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=3),
    st.lists(st.integers(-5, 5), max_size=3),
    st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
)


@pytest.fixture(scope="module")
def action_envs():
    return {False: MazeEnv(), True: MazeEnv(action_type="continuous")}


@PROPERTY
@given(action=ACTIONS, continuous=st.booleans())
def test_random_actions_step_or_are_refused_without_moving(action_envs, action, continuous):
    env = action_envs[continuous]
    env.reset(seed=0)
    before = env.sim.pose
    try:
        env.step(action)
    except ConfigError as err:
        assert "\n" not in str(err) and str(err).startswith(f"action {describe(action)}")
        assert env.sim.pose == before
        return
    if continuous:
        arr = np.asarray(action, dtype=float)
        assert arr.shape == (2,) and np.isfinite(arr).all() and np.abs(arr).max() <= 1
    else:
        assert not isinstance(action, bool) and action in (0, 1, 2, 3)


@PROPERTY
@given(actions=st.one_of(ACTIONS, st.lists(st.integers(-3, 6), min_size=2, max_size=2)))
def test_random_vector_actions_step_or_are_refused(actions):
    env = MazeVectorEnv(2)
    env.reset(seed=0)
    try:
        env.step(actions)
    except ConfigError as err:
        assert "\n" not in str(err)
        return
    assert np.asarray(actions).shape == (2,) and np.isin(actions, [0, 1, 2, 3]).all()


@PROPERTY
@given(
    task=st.dictionaries(st.sampled_from(["random", "dynamics", "physics_substeps", "y"]), JUNK),
    limit=st.one_of(st.none(), JUNK),
)
def test_random_dm_control_kwargs_load_or_name_the_bad_one(task, limit):
    env_kwargs = None if limit is None else {"time_limit": limit}
    try:
        dmc.load("corridor", "navigate", task_kwargs=task, environment_kwargs=env_kwargs)
    except ConfigError as err:
        message = str(err)
        assert "\n" not in message
        given_ = {**task, **(env_kwargs or {})}
        assert any(k in message or describe(v) in message for k, v in given_.items()), message


def test_parse_layout_is_the_same_check_as_load_layout():
    text = "start: 1 1\nstart: 2 1\ngrid:\n...G\n"
    assert refused(lambda: parse_layout(text)) == refused(lambda: load_layout(text))
