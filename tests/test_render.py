import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from soda_bench.envs import gl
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


def test_render_size_is_checked():
    env = gym.make("soda_bench/TMaze-v0", render_mode="rgb_array", render_size=(10, 10))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="render height=10 is not allowed"):
        env.render()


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
        gl.make_context(64, 64)
    text = str(err.value)
    assert "libegl1" in text and "libosmesa6" in text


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
