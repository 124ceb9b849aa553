"""How the package compiles (soda_bench/jit.py): one decorator, the cache keyed by every
compiled source, and kernels without numba's reference counting that neither leak nor free
early."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numba
import pytest

from soda_bench import jit, world
from soda_bench.agents import fast, fast_climb, features, gng
from soda_bench.envs import vector_env

PKG = Path(jit.__file__).parent


def test_every_compiled_module_keys_the_numba_cache():
    sources = {str(p.relative_to(PKG)): p.read_text() for p in PKG.rglob("*.py")}
    # The flags live in one place: no module compiles with numba.njit itself.
    assert [n for n, text in sources.items() if "numba.njit" in text and n != "jit.py"] == []
    imports = re.compile(r"^from \.+jit import compiled", re.M)
    using = {n for n, text in sources.items() if imports.search(text)}
    assert using and using <= set(jit.COMPILED_SOURCES)
    assert "jit.py" in jit.COMPILED_SOURCES  # the flags are not part of numba's own cache key
    assert str(jit.cache_dir()) == numba.config.CACHE_DIR
    assert jit.sources_digest() in numba.config.CACHE_DIR


def test_an_inlined_function_cannot_allocate_on_its_own():
    with pytest.raises(ValueError, match="allocates=True with inline=True"):
        jit.compiled(allocates=True, inline=True)


@pytest.mark.parametrize(
    "kernel",
    [
        world.step,
        world.reset_scan,
        world._faces,
        features.sq_distances,
        fast._pose_step,
        fast.act_code,
        fast.trajectory_follow,
        fast.hill_climb,
        fast._a0_steps,
        fast.sarsa_update,
        fast_climb.climb,
        gng.gng_step,
        vector_env._step_kernel,
    ],
    ids=lambda k: k.__name__,
)
def test_the_per_step_kernels_run_without_reference_counting(kernel):
    assert kernel.targetoptions["_nrt"] is False


@pytest.mark.parametrize("kernel", [world.cast, fast.option, fast.smdp_begin, fast.a1_episode])
def test_the_allocating_functions_say_so(kernel):
    assert kernel.targetoptions["_nrt"] is True


_BALANCE = """
import json
import numba
import numpy as np
from numba.core.runtime import rtsys
from soda_bench.agents import FeatureMap, SodaAgent, gng_config, train_gng
from soda_bench.envs.config import MazeConfig
from soda_bench.envs.registration import make_vector_env
from soda_bench.envs.scan_env import ScanEnv

def stats():
    s = rtsys.get_allocation_stats()
    return [s.alloc, s.free, s.mi_alloc, s.mi_free]

numba.njit(lambda: 0)()  # the runtime starts (and its counters with it) at a first compile
work = []
def checked(name, fn):
    before = stats()
    fn()
    after = stats()
    work.append((name, [a - b for a, b in zip(after, before)]))

def gng():
    global feats
    g = train_gng(ScanEnv(), gng_config("literal", lam=400), steps=6_000, seed=3)
    feats = FeatureMap(g.W)
checked("gng training and walk", gng)
for challenge in (None, "medium"):
    for condition in ("A0", "A1", "A2"):
        def play():
            env = ScanEnv(MazeConfig(challenge=challenge), max_episode_steps=600)
            agent = SodaAgent(env, feats, condition=condition, seed=5, compiled=True)
            for _ in range(3):
                agent.run_episode()
        checked(f"{condition} under {challenge}", play)
def vec():
    env = make_vector_env(4)
    env.reset(seed=1)
    for i in range(300):
        env.step(np.full(4, i % 4))
    env.close()
checked("native vector env", vec)
print(json.dumps(work))
"""


def test_the_compiled_work_frees_every_array_it_allocates_once():
    """numba's runtime counts what it allocates and frees (``NUMBA_NRT_STATS``): over GNG
    training, A0, A1 and A2 episodes in the exact world and under a challenge, and the
    native vector env, every allocation is freed, once. A kernel that returned an array its
    caller never owned would show as a free too many (or crash), an allocating function's
    array handed to a kernel and never freed as a leak."""
    env = {**os.environ, "NUMBA_NRT_STATS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", _BALANCE], env=env, capture_output=True, text=True, check=True
    ).stdout
    work = json.loads(out.strip().splitlines()[-1])
    assert len(work) == 8
    for name, (alloc, free, mi_alloc, mi_free) in work:
        assert (alloc, mi_alloc) == (free, mi_free), name
