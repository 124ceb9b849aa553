import numpy as np
import pytest

import soda_bench  # noqa: F401 - registers the envs and picks MUJOCO_GL before mujoco loads
from soda_bench.envs.layouts import LAYOUTS_DIR


def layout_with_start(name: str, x: float, y: float, heading_deg: float) -> str:
    """A shipped layout's text with another start pose: poses for tests come from data."""
    lines = (LAYOUTS_DIR / f"{name}.txt").read_text().splitlines()
    return "\n".join(
        f"start: {x} {y} {heading_deg}" if ln.startswith("start:") else ln for ln in lines
    )


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A GNG cache of the test module's own (tiny GNGs train in a moment)."""
    return tmp_path_factory.mktemp("gng_cache")
