"""Episodes to mp4: run a policy in a rendering env and write its frames with imageio-ffmpeg."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np


def write_mp4(frames: list[np.ndarray], out: str | Path, *, fps: int = 10) -> Path:
    """Write RGB frames to an H.264 mp4; the size should be a multiple of 16 on each side."""
    import imageio.v2 as imageio

    if not frames:
        raise ValueError("no frames to write")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with imageio.get_writer(out, fps=fps, codec="libx264", macro_block_size=16) as writer:
        for frame in frames:
            writer.append_data(frame)
    return out


def count_mp4_frames(path: str | Path) -> int:
    """Decode ``path`` and count its frames (the reader's nframes metadata is unreliable)."""
    import imageio.v2 as imageio

    with imageio.get_reader(path) as reader:
        return sum(1 for _ in reader)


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
        raise ValueError("record_episode needs an env made with render_mode='rgb_array'")
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    frames = [env.render()]
    steps, ret, collisions = 0, 0.0, 0
    done = False
    while not done and (max_steps is None or steps < max_steps):
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        steps += 1
        ret += reward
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
