"""Episodes to mp4: run a policy in a rendering env and write its frames with imageio-ffmpeg."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np

from .atomic import atomic_path
from .envs.config import is_integer, is_number
from .envs.layouts import describe
from .errors import ConfigError, StoreError


def write_mp4(frames: list[np.ndarray], out: str | Path, *, fps: float = 10) -> Path:
    """Write RGB frames to an H.264 mp4, whole or not at all (a temporary file renamed onto
    ``out``: a killed or failed write leaves no truncated video). The size should be a
    multiple of 16 on each side (imageio pads it otherwise)."""
    import imageio.v2 as imageio

    frames = _check_frames(frames)
    if not (is_number(fps) and math.isfinite(fps) and fps > 0):
        raise ConfigError(f"fps={describe(fps)} is not allowed; use a number > 0")
    out = Path(out)
    # The temporary file ends in .mp4 whatever ``out`` is called (ffmpeg picks the container
    # from the name), and the writer closes, the file complete, before the rename.
    with (
        atomic_path(out, suffix=".mp4") as tmp,
        imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=16) as writer,
    ):
        for frame in frames:
            # Some imageio releases type __enter__ as returning the base class, not the Writer;
            # others (2.39) leave get_writer untyped: unused-ignore keeps mypy quiet on both.
            writer.append_data(frame)  # type: ignore[attr-defined, unused-ignore]
    return out


def _check_frames(frames: Any) -> list[np.ndarray]:
    """``frames`` as a list of equal (height, width, 3) uint8 arrays, or a ConfigError."""
    if isinstance(frames, np.ndarray) and frames.ndim == 4:
        frames = list(frames)
    if not isinstance(frames, (list, tuple)) or not frames:
        raise ConfigError(
            f"frames={describe(frames)} is not allowed: no frames to write; use a non-empty "
            "list of (height, width, 3) uint8 RGB arrays"
        )
    first = frames[0]
    for i, frame in enumerate(frames):
        if not (
            isinstance(frame, np.ndarray)
            and frame.dtype == np.uint8
            and frame.ndim == 3
            and frame.shape[2] == 3
            and frame.shape == getattr(first, "shape", None)
        ):
            shape = getattr(frame, "shape", None)
            raise ConfigError(
                f"frame {i} ({type(frame).__name__}, shape {shape}) is not allowed; every frame "
                "is a (height, width, 3) uint8 RGB array of the first frame's size"
            )
    return list(frames)


def count_mp4_frames(path: str | Path) -> int:
    """Decode ``path`` and count its frames (the reader's nframes metadata is unreliable)."""
    import imageio.v2 as imageio

    path = Path(path)
    if not path.is_file():
        raise StoreError(path, "video file does not exist")
    try:
        with imageio.get_reader(path) as reader:
            # cast: imageio's stubs type __enter__ as returning the base class, not the Reader.
            return sum(1 for _ in cast("Iterable[np.ndarray]", reader))
    except (OSError, RuntimeError, ValueError) as err:
        reason = " ".join(str(err).split())[:200]
        raise StoreError(path, f"is not a readable video ({reason})") from None


def record_episode(
    env: gym.Env,
    policy: Callable[[np.ndarray, dict[str, Any]], Any],
    *,
    seed: int | None = None,
    max_steps: int | None = None,
    every: int = 1,
) -> tuple[list[np.ndarray], dict[str, Any]]:
    """Run one episode (or ``max_steps`` steps) and return every ``every``-th frame plus a
    summary: steps, return, collisions, success. The first and last frames are always kept."""
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ConfigError("record_episode needs an env made with render_mode='rgb_array'")
    if not callable(policy):
        raise ConfigError(
            f"policy={describe(policy)} is not allowed; use a callable (obs, info) -> action"
        )
    if max_steps is not None and not (is_integer(max_steps) and max_steps >= 0):
        raise ConfigError(
            f"max_steps={describe(max_steps)} is not allowed; use None or an integer >= 0"
        )
    if not (is_integer(every) and every >= 1):
        raise ConfigError(f"every={describe(every)} is not allowed; use an integer >= 1")
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    frames: list[Any] = [env.render()]  # rgb_array frames (Gymnasium types any RenderFrame)
    steps, ret, collisions = 0, 0.0, 0
    done = False
    while not done and (max_steps is None or steps < max_steps):
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        steps += 1
        ret += cast(float, reward)  # Gymnasium types it SupportsFloat
        collisions += bool(info["collided"])
        done = terminated or truncated
        if steps % every == 0 or done or steps == max_steps:
            frames.append(env.render())
    summary = {
        "steps": steps,
        "return": ret,
        "collisions": collisions,
        "success": bool(info["is_success"]),
        "frames": len(frames),
    }
    return frames, summary
