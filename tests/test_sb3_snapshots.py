"""python -m soda_bench.measure.sb3_snapshots: a running store's SB3 checkpoints copied as they
come, and each one's policy looked at."""

import math
import sqlite3

import pytest

pytest.importorskip("stable_baselines3")

from soda_bench.experiments.lineup.sb3 import train_sb3
from soda_bench.measure import sb3_snapshots as snap


@pytest.fixture(scope="module")
def blobs():
    """A short PPO run's checkpoints (one a rollout), as the store would hold them in turn."""
    taken = []
    train_sb3(
        "ppo",
        layout="tmaze",
        seed=5,
        budget_steps=12_000,
        max_episode_steps=300,
        checkpoint=lambda episodes, steps, blob: taken.append(blob),
        checkpoint_every_s=0,
    )
    assert len(taken) >= 2
    return taken


def _store(path, run_id, done, blob, finished=None):
    with sqlite3.connect(path / "results.sqlite") as c:
        c.execute(
            "CREATE TABLE IF NOT EXISTS runs (run_id TEXT PRIMARY KEY, episodes_done INTEGER, "
            "checkpoint BLOB, finished REAL)"
        )
        c.execute("INSERT OR REPLACE INTO runs VALUES (?, ?, ?, ?)", (run_id, done, blob, finished))


def test_watch_copies_each_new_checkpoint_once_and_skips_finished_runs(tmp_path, blobs):
    store, to = tmp_path / "store", tmp_path / "snaps"
    store.mkdir()
    _store(store, "ppo-g0-r0", 3, blobs[0])
    _store(store, "ppo-g1-r0", 9, blobs[1], finished=1.0)  # a finished run: nothing to watch
    assert snap.watch(store, to, once=True) == 1
    assert snap.watch(store, to, once=True) == 0  # the same checkpoint again: kept once
    _store(store, "ppo-g0-r0", 7, blobs[1])
    assert snap.watch(store, to, once=True) == 1
    names = sorted(p.name for p in to.glob("*.ckpt"))
    assert [n.rsplit("-", 1)[0] for n in names] == ["ppo-g0-r0-ep00003", "ppo-g0-r0-ep00007"]
    assert (to / names[1]).read_bytes() == blobs[1]
    # A new watcher on the same folder knows what it holds.
    assert snap.watch(store, to, once=True) == 0


def test_look_plays_each_snapshots_policy_and_reads_what_its_update_logged(tmp_path, blobs):
    for k in (0, len(blobs) - 1):
        (tmp_path / f"ppo-g0-r0-ep{k:05d}-{k:012d}.ckpt").write_bytes(blobs[k])
    rows = snap.look(tmp_path, episodes=3)
    assert [r["run"] for r in rows] == ["ppo-g0-r0"] * 2
    assert rows[0]["steps"] < rows[1]["steps"]
    assert rows[0]["lr"] > rows[1]["lr"] > 0  # the shipped PPO's rate decays over the budget
    for r in rows:
        for how in ("sampled", "greedy"):
            assert 0 <= r[f"{how}_success"] <= 1 and 0 < r[f"{how}_steps"] <= 300
            assert 0 <= r[f"{how}_clear"] <= 1
            assert 0 < r[f"{how}_entropy"] <= math.log(4) + 1e-6
            assert 0.25 - 1e-6 <= r[f"{how}_top"] <= 1
        v = r["sampled_frozen"]  # a share of the critic's last hidden units
        assert 0 <= v <= 1 and r["sampled_value_std"] >= 0 and r["sampled_adv_std"] >= 0
    # The second snapshot was taken after an update: SB3 logged its entropy and KL.
    assert rows[1]["entropy_loss"] < 0 and rows[1]["approx_kl"] >= 0
    table = snap.format_rows(rows)
    assert table.count("ppo-g0-r0") == 2 and "greedy" in table


def test_probe_trains_the_shipped_entry_and_may_swap_its_activation(tmp_path):
    import pickle

    from torch import nn

    from soda_bench.experiments.lineup.sb3 import read_sb3_checkpoint

    kw = dict(seed=5, stop=8_000, budget=12_000, every_s=0, max_episode_steps=300)
    plain, played = snap.probe(tmp_path / "plain", **kw)
    relu, _ = snap.probe(tmp_path / "relu", activation="relu", **kw)
    assert plain and all(p.name.startswith("ppo-default-s5-ep") for p in plain)
    assert relu and all(p.name.startswith("ppo-relu-s5-ep") for p in relu)
    for files, want in ((plain, nn.Tanh), (relu, nn.ReLU)):  # SB3's PPO default is tanh
        ck = read_sb3_checkpoint(files[-1].read_bytes())
        assert 8_000 <= ck.steps_done < 8_000 + 16 * 256  # stopped at the first rollout past it
        model = pickle.loads(ck.state)["model"]
        assert want in {type(m) for m in model.policy.mlp_extractor.modules()}
    normed, _ = snap.probe(tmp_path / "norm", normalize=True, **kw)
    assert normed and all(p.name.startswith("ppo-default-normalized-s5-ep") for p in normed)
    model = pickle.loads(read_sb3_checkpoint(normed[-1].read_bytes()).state)["model"]
    assert model.get_vec_normalize_env() is not None
    (row,) = snap.look(tmp_path / "norm", episodes=2)[-1:]
    assert 0 <= row["sampled_success"] <= 1 and 0 <= row["sampled_frozen"] <= 1
    # With no swap it is the shipped run itself (a tuning trial replays at its budget): its
    # episodes are the first of train_sb3's run of the same seed and budget.
    whole = train_sb3("ppo", layout="tmaze", seed=5, budget_steps=12_000, max_episode_steps=300)
    assert played and len(played) < len(whole.episodes)
    strip = lambda eps: [{k: v for k, v in e.items() if k != "wall_time"} for e in eps]
    assert strip(played) == strip(whole.episodes[: len(played)])
