"""Checkpoints are written compressed, old uncompressed ones still read, and an npz that would
unpack past the bound is refused before it inflates."""

import io
import zipfile
from pathlib import Path

import numpy as np
import pytest

from soda_bench.agents import FeatureMap, SodaAgent, gng_config, train_gng
from soda_bench.agents.checkpoint import MAX_UNPACKED, pack_checkpoint, unpack_checkpoint
from soda_bench.envs.config import MazeConfig
from soda_bench.envs.scan_env import ScanEnv

PUBLISHED = Path(__file__).resolve().parents[1] / "published"


def _agent():
    gng = train_gng(
        ScanEnv(MazeConfig(layout="short")), gng_config("calibrated"), steps=2000, seed=0
    )
    agent = SodaAgent(
        ScanEnv(MazeConfig(layout="short")), FeatureMap(gng.W), condition="A1", seed=1
    )
    for _ in range(3):
        agent.run_episode()
    return agent


def test_a_checkpoint_is_compressed_and_comes_back_whole():
    agent = _agent()
    blob = pack_checkpoint(agent)
    with zipfile.ZipFile(io.BytesIO(blob)) as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_DEFLATED}
    state = unpack_checkpoint(blob)
    assert np.array_equal(state["Q"], agent.Q) and state["episodes_done"] == 3
    again = SodaAgent(agent.env, agent.features, condition="A1", seed=1)
    again.load_state_dict(state)
    assert [again.run_episode()[0].steps for _ in range(2)] == [
        agent.run_episode()[0].steps for _ in range(2)
    ]


def test_an_uncompressed_published_checkpoint_still_reads():
    blob = (PUBLISHED / "paper" / "checkpoints" / "A1-g0-r0.npz").read_bytes()
    with zipfile.ZipFile(io.BytesIO(blob)) as z:
        assert {i.compress_type for i in z.infolist()} == {zipfile.ZIP_STORED}
    state = unpack_checkpoint(blob)
    assert state["Q"].ndim == 2 and state["episodes_done"] == 5000


def test_a_zip_bomb_is_refused_before_it_inflates(monkeypatch):
    """The declared sizes are read before any member inflates: a checkpoint that says it
    unpacks past the bound (here the bound is set below a real one's size) is refused."""
    from soda_bench.agents import checkpoint

    blob = pack_checkpoint(_agent())
    unpacked = sum(i.file_size for i in zipfile.ZipFile(io.BytesIO(blob)).infolist())
    monkeypatch.setattr(checkpoint, "MAX_UNPACKED", unpacked - 1)
    with pytest.raises(ValueError, match=f"unpack to {unpacked:,} bytes, more than the"):
        unpack_checkpoint(blob)
    assert MAX_UNPACKED == 1 << 30
