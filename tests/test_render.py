import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from soda_bench.envs import gl
from soda_bench.envs.render import MazeRenderer
from soda_bench.errors import ConfigError, SodaBenchError
from soda_bench.policies import ScriptedPolicy
from soda_bench.video import count_mp4_frames, record_episode, write_mp4

ROBOT_BLUE = np.array([51, 102, 217])  # body_vis rgba 0.2 0.4 0.85, lit


def test_frame_is_not_blank_and_shows_maze_and_robot():
    env = gym.make("soda_bench/TMaze-v0", render_mode="rgb_array", render_beams=False)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert frame.std() > 20  # walls, floor and robot differ
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10
    # The robot is blue, the goal green: both are in the frame.
    blue = (frame[..., 2] > 150) & (frame[..., 0] < 120)
    green = (frame[..., 1] > 150) & (frame[..., 0] < 150) & (frame[..., 2] < 150)
    assert blue.sum() > 100 and green.sum() > 100
    env.close()


def test_beams_can_be_switched_and_the_robot_moves_in_the_frame():
    with_beams = gym.make("soda_bench/TMaze-v0", render_mode="rgb_array", render_beams=True)
    without = gym.make("soda_bench/TMaze-v0", render_mode="rgb_array", render_beams=False)
    with_beams.reset(seed=0)
    without.reset(seed=0)
    a, b = with_beams.render(), without.render()
    reddish = lambda f: ((f[..., 0] > 200) & (f[..., 1] < 150)).sum()
    assert reddish(a) > 10 * max(reddish(b), 1)
    for _ in range(40):
        without.step(0)
    assert not np.array_equal(without.render(), b)
    with_beams.close()
    without.close()


@pytest.mark.parametrize("drive", ["direct", "geared"])
def test_a_physics_frame_draws_the_analytic_scans_beams(drive):
    """A physics env steps a model without beam sites; its frames come from a full twin at
    its pose, whose rays are the scan's: drawn, and moving with the robot."""
    env = gym.make(
        "soda_bench/TMaze-v0", render_mode="rgb_array", dynamics="physics", physics_drive=drive
    )
    env.reset(seed=0)
    assert env.unwrapped.sim.model.nsensor == 0
    first = env.render()
    reddish = lambda f: ((f[..., 0] > 200) & (f[..., 1] < 150)).sum()
    assert reddish(first) > 1000 and first.std() > 20
    for _ in range(10):
        env.step(0)
    moved = env.render()
    assert not np.array_equal(moved, first)
    env.unwrapped.render_beams = False
    assert reddish(env.render()) * 10 < reddish(moved)
    env.close()


def red(frame):
    return (frame[..., 0] > 180) & (frame[..., 1] < 110) & (frame[..., 2] < 110)


def test_beams_and_decision_markers_are_drawn_where_they_belong():
    # mujoco.Renderer's scene takes the 180 rangefinder rays and the markers added to it.
    env = gym.make("soda_bench/TMaze-v0", render_mode="rgb_array", render_beams=False)
    env.reset(seed=0)
    base = env.unwrapped
    plain = env.render()
    assert not red(plain).any()  # no beams, no markers: nothing red in the maze
    base.render_markers.append((3.0, 2.0, 0.0))  # a decision pose, heading +x
    marked = env.render()
    changed = np.abs(marked.astype(int) - plain.astype(int)).sum(axis=2) > 0
    assert changed.sum() > 50 and red(marked)[changed].mean() > 0.8  # the arrow, in red
    # Where the top camera puts (3, 2): its centre and view height are the model's.
    model, cam = base.sim.model, mujoco_camera(base.sim.model)
    (cx, cy), px = model.cam_pos[cam, :2], marked.shape[0] / model.cam_fovy[cam]
    col, row = 320 + (3.0 - cx) * px, 240 - (2.0 - cy) * px
    rows, cols = np.nonzero(changed)
    assert abs(rows.mean() - row) < 0.2 * px and 0 <= cols.min() - col < 0.2 * px
    base.render_beams = True
    beamed = env.render()
    assert red(beamed).sum() > red(marked).sum() + 1000  # the beams fan out from the robot
    scene = base._renderer._renderer.scene
    assert scene.ngeom == model.ngeom + model.nsensor + 1 - hidden_geoms(model)
    base.render_markers[:] = [(1.5 + 0.01 * i, 1.5, 0.0) for i in range(3000)]
    env.render()  # more markers than the scene holds: the first MAX_MARKERS are drawn
    assert scene.ngeom == scene.maxgeom
    env.close()


def hidden_geoms(model):
    # Geoms of the groups MuJoCo hides by default (3 and up): not in the scene.
    return int((model.geom_group >= 3).sum())


def test_a_closed_renderer_refuses_to_render_and_closes_again_quietly():
    env = gym.make("soda_bench/TMaze-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    renderer = env.unwrapped._renderer
    assert renderer.backend == os.environ["MUJOCO_GL"]
    renderer.close()
    renderer.close()
    with pytest.raises(RuntimeError, match="after close"):
        renderer.render(env.unwrapped.sim.data)
    env.close()


def test_renders_on_soda_benchs_backend_when_mujoco_was_imported_first():
    # MuJoCo picks its GL class from MUJOCO_GL when first imported: unset, that is glfw, which
    # has no display here. The renderer still gets the backend soda_bench picked after.
    code = (
        "import mujoco, os\n"
        "import gymnasium as gym, soda_bench\n"
        "e = gym.make('soda_bench/TMaze-v0', render_mode='rgb_array')\n"
        "e.reset(seed=0)\n"
        "assert e.render().std() > 20\n"
        "print(e.unwrapped._renderer.backend, os.environ['MUJOCO_GL'])\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    backend, chosen = run.stdout.split()
    assert backend == chosen and backend in ("egl", "osmesa")
    assert "Traceback" not in run.stderr and "Exception ignored" not in run.stderr, run.stderr


@pytest.mark.parametrize("size", [(10, 10), (0, 640), (480, 10**6), "big", (480,), (480.0, 640)])
def test_render_size_is_checked_when_the_env_is_made(size):
    with pytest.raises(ConfigError, match=r"render_size=.* is not allowed.*16\.\.1280"):
        gym.make("soda_bench/TMaze-v0", render_mode="rgb_array", render_size=size)


def test_the_renderer_checks_its_size_too():
    model = gym.make("soda_bench/TMaze-v0").unwrapped.sim.model
    with pytest.raises(ConfigError, match=r"render height=10 is not allowed.*16\.\.1280"):
        MazeRenderer(model, 10, 64)


def test_mp4_decodes_to_the_expected_number_of_frames(tmp_path):
    env = gym.make("soda_bench/Corridor-v0", render_mode="rgb_array")
    frames, summary = record_episode(env, ScriptedPolicy(env.unwrapped.layout), seed=0)
    env.close()
    assert summary["success"] and summary["steps"] == 120
    assert len(frames) == summary["steps"] + 1  # the reset frame plus one per step
    out = write_mp4(frames, tmp_path / "run.mp4")
    assert count_mp4_frames(out) == len(frames)


def test_missing_backend_error_names_the_package(monkeypatch):
    def broken(backend):
        raise ImportError(f"cannot load the {backend} library")

    monkeypatch.setattr(gl, "_context_class", broken)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(gl.sys, "platform", "linux")
    with pytest.raises(RuntimeError) as err:
        gl.make_renderer(tiny_model(), 64, 64, max_geom=100)
    text = str(err.value)
    assert "libegl1" in text and "libosmesa6" in text


def tiny_model():
    import mujoco

    return mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")


def test_backends_are_tried_egl_then_osmesa_and_mujocos_own_choice_is_left_as_it_was(
    monkeypatch,
):
    import mujoco

    real, working = gl._context_class, os.environ["MUJOCO_GL"]  # the one import picked
    tried = []

    def egl_broken(backend):
        tried.append(backend)
        if backend == "egl":
            raise ImportError("cannot load the EGL library")
        return real(working)  # whichever library this machine has stands in for OSMesa

    module = sys.modules[mujoco.Renderer.__module__].gl_context
    before = getattr(module, "GLContext", None)
    monkeypatch.setattr(gl, "_context_class", egl_broken)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(gl.sys, "platform", "linux")
    renderer, backend = gl.make_renderer(tiny_model(), 32, 48, max_geom=10)
    try:
        assert tried == ["egl", "osmesa"] and backend == "osmesa"
        assert isinstance(renderer, mujoco.Renderer) and renderer.scene.maxgeom == 10
        assert isinstance(renderer._gl_context, real(working))
        assert renderer.render().shape == (32, 48, 3)
    finally:
        renderer.close()
    assert getattr(module, "GLContext", None) is before


def test_default_backend_respects_the_user_and_picks_egl_then_osmesa(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert gl.set_default_backend() == "osmesa"
    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.setattr(gl.sys, "platform", "linux")
    monkeypatch.setattr(gl.ctypes.util, "find_library", lambda name: name == "OSMesa" or None)
    assert gl.set_default_backend() == "osmesa" and os.environ["MUJOCO_GL"] == "osmesa"
    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.setattr(gl.sys, "platform", "darwin")
    assert gl.set_default_backend() is None and "MUJOCO_GL" not in os.environ


def test_import_sets_a_headless_default_only_when_unset():
    code = "import os, soda_bench; print(os.environ.get('MUJOCO_GL'))"
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    unset = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert unset.stdout.strip() in ("egl", "osmesa")
    env["MUJOCO_GL"] = "glfw"
    user = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert user.stdout.strip() == "glfw"


def test_missing_backend_error_is_one_line_and_the_users_to_fix(monkeypatch):
    def broken(backend):
        raise ImportError(f"cannot load the {backend} library\nsecond line")

    monkeypatch.setattr(gl, "_context_class", broken)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    with pytest.raises(SodaBenchError) as err:
        gl.make_renderer(tiny_model(), 64, 64, max_geom=100)
    assert isinstance(err.value, RuntimeError) and "\n" not in str(err.value)
    assert "MUJOCO_GL=egl failed" in str(err.value) and "libegl1" in str(err.value)


def test_exit_without_close_after_rendering_prints_nothing():
    # Envs that rendered and were never closed: freed at interpreter exit, without a traceback
    # (MuJoCo's GL context and this module's globals are half torn down by then).
    code = (
        "import gymnasium as gym, soda_bench\n"
        "envs = [gym.make('soda_bench/TMaze-v0', render_mode='rgb_array') for _ in range(3)]\n"
        "for e in envs:\n"
        "    e.reset(seed=0)\n"
        "    assert e.render().shape == (480, 640, 3)\n"
        "envs[0].close()\n"
        "print('rendered')\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == "rendered", run.stderr
    assert "Traceback" not in run.stderr and "Exception ignored" not in run.stderr, run.stderr


def test_a_maze_bigger_than_mujocos_fovy_limit_builds_and_renders():
    # A 200 x 200 grid of 1 m cells: MuJoCo refuses a camera fovy >= 180 in the MJCF, so the
    # compiled model gets the true view height; its frame shows walls and floor.
    n = 200
    rows = ["#" * n] + ["#" + "." * (n - 2) + "#" for _ in range(n - 2)] + ["#" * n]
    rows[n // 2] = "#" * (n // 2) + "." * (n // 2 - 1) + "#"
    text = "start: 1.5 1.5 0\ngoal: 5.5 1.5\ngrid:\n" + "\n".join(rows)
    env = gym.make("soda_bench/TMaze-v0", layout=text, render_mode="rgb_array")
    env.reset(seed=0)
    model = env.unwrapped.sim.model
    top = mujoco_camera(model)
    assert model.cam_fovy[top] > 200  # beyond what the MJCF may say
    frame = env.render()
    wall = frame.mean(axis=2) < 140  # walls are darker than the floor
    assert 0.02 < wall.mean() < 0.5 and wall[frame.shape[0] // 2].mean() > 0.3  # the middle wall
    env.close()
    from soda_bench import dmc  # the dm-control Physics of such a maze builds too

    assert dmc.MazePhysics.from_config(env.unwrapped.config).model.cam_fovy[top] > 200


def mujoco_camera(model):
    import mujoco

    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "top")


def test_mp4_is_written_whole_or_not_at_all(tmp_path, monkeypatch):
    import imageio.v2 as imageio

    frames = [np.zeros((32, 48, 3), dtype=np.uint8) for _ in range(3)]
    out = tmp_path / "sub" / "clip.mp4"
    real = imageio.get_writer

    class Failing:
        def __init__(self, *args, **kwargs):
            self.inner = real(*args, **kwargs)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.inner.close()

        def append_data(self, frame):
            raise OSError("disk full")

    monkeypatch.setattr(imageio, "get_writer", Failing)
    with pytest.raises((OSError, SodaBenchError), match="disk full"):  # atomic.py may wrap it
        write_mp4(frames, out)
    assert not out.exists() and list(out.parent.iterdir()) == []  # no temp file left either
    monkeypatch.setattr(imageio, "get_writer", real)
    write_mp4(frames, tmp_path / "clip.video")  # an mp4 whatever the name
    assert (tmp_path / "clip.video").read_bytes()[4:8] == b"ftyp"
    write_mp4(frames, out)
    assert count_mp4_frames(out) == 3 and [p.name for p in out.parent.iterdir()] == ["clip.mp4"]
