"""SB3 runs checkpoint as they train and resume, bit for bit, to the uninterrupted run."""

import pickle
import sqlite3

import numpy as np
import pytest
from experiment_helpers import rows, tiny

from soda_bench.agents import gng_config, train_gng
from soda_bench.envs.scan_env import ScanEnv
from soda_bench.envs.vector_env import MazeVectorEnv
from soda_bench.errors import ConfigError, RunFailed
from soda_bench.experiments.records.runs import DB_NAME, Batch, gng_prototypes, plan, play_batch
from soda_bench.experiments.records.store import Store

pytest.importorskip("stable_baselines3")

from soda_bench.experiments.lineup import sb3 as sb3_module
from soda_bench.experiments.lineup.sb3 import read_sb3_checkpoint, train_sb3


@pytest.fixture(scope="module")
def gng_file(tmp_path_factory):
    g = train_gng(ScanEnv(), gng_config("literal", lam=500), steps=8000, seed=0)
    return str(g.save(tmp_path_factory.mktemp("gng") / "g.npz", meta={"layout": "tmaze"}))


def strip(episodes):
    return [{k: v for k, v in e.items() if k != "wall_time"} for e in episodes]


# (agent, hyperparameters, budget): every kind of SB3 loop and env a run here uses. DQN's
# shipped replay buffer makes a 150 MB checkpoint, so the test's DQN is the same algorithm on
# the same native 16-robot vector env with a small buffer.
CASES = [
    ("ppo", None, 20_000),  # on-policy, the native vector env, torch's RNG
    # on-policy, one env (DummyVecEnv, Monitor): the shipped a2c steps 16 robots since the
    # comparison's runs, so the one-env loop is SB3's own A2C with its n_steps
    ("stable_baselines3:A2C", {"n_steps": 16}, 3_000),
    (
        "stable_baselines3:DQN",
        {"buffer_size": 2000, "learning_starts": 500, "n_envs": 16, "target_update_interval": 300},
        6_000,
    ),  # off-policy: replay buffer, ε-greedy from numpy's RNG, target network
    ("dqn-options", None, 12_000),  # off-policy on the options env (GNG, options in flight)
    # the zoo's normalize: VecNormalize's running statistics travel in the checkpoint
    ("stable_baselines3:PPO", {"n_envs": 16, "n_steps": 128, "normalize": True}, 12_000),
]


@pytest.mark.parametrize(
    ("agent", "hyperparameters", "budget"),
    CASES,
    ids=[c[0] + ("-normalize" if (c[1] or {}).get("normalize") else "") for c in CASES],
)
def test_a_run_resumed_from_any_checkpoint_has_the_uninterrupted_runs_episodes(
    agent, hyperparameters, budget, gng_file
):
    kw = {
        "layout": "tmaze",
        "seed": 5,
        "budget_steps": budget,
        "max_episode_steps": 300,
        "gng_path": gng_file,
        "hyperparameters": hyperparameters,
    }
    clean = train_sb3(agent, **kw)
    taken = []
    sink = lambda episodes, steps, blob: taken.append((episodes, steps, blob))
    checkpointed = train_sb3(agent, **kw, checkpoint=sink, checkpoint_every_s=0)
    sent = [e for episodes, _, _ in taken for e in episodes]
    # Taking checkpoints changes nothing, and every episode is handed out once.
    assert strip(sent + checkpointed.episodes) == strip(clean.episodes)
    assert checkpointed.steps_spent == clean.steps_spent
    assert len(taken) >= 3 and len(clean.episodes) >= 10
    for k in (1, len(taken) // 2, len(taken) - 1):
        episodes_before = [e for episodes, _, _ in taken[: k + 1] for e in episodes]
        header = read_sb3_checkpoint(taken[k][2])
        assert header.episodes_done == len(episodes_before)
        assert header.steps_done == taken[k][1]
        np.random.seed(123)  # a fresh process's RNGs are anything: the checkpoint restores them
        import torch

        torch.manual_seed(321)
        resumed = train_sb3(agent, **kw, resume=taken[k][2])
        assert strip(episodes_before + resumed.episodes) == strip(clean.episodes), k
        assert resumed.steps_spent == clean.steps_spent


def test_a_checkpoint_is_read_only_by_the_versions_that_wrote_it(monkeypatch):
    taken = []
    train_sb3(
        "a2c",
        layout="short",
        seed=0,
        budget_steps=200,
        max_episode_steps=50,
        checkpoint=lambda e, s, blob: taken.append(blob),
        checkpoint_every_s=0,
    )
    blob = taken[-1]
    assert read_sb3_checkpoint(blob).versions["stable_baselines3"]
    with pytest.raises(ValueError, match="not an SB3 checkpoint"):
        read_sb3_checkpoint(b"PK\x03\x04 an npz")
    cut = blob.index(b"\n", len(b"soda-bench sb3 checkpoint\n"))
    with pytest.raises(ValueError, match="its header is damaged"):
        read_sb3_checkpoint(blob[:30] + b"{" + blob[cut:])
    here = read_sb3_checkpoint(blob).versions
    monkeypatch.setattr(sb3_module, "_versions", lambda: {**here, "torch": "9.9"})
    with pytest.raises(ValueError, match=r"torch .* \(here 9\.9\).*the versions that wrote it"):
        read_sb3_checkpoint(blob)
    with pytest.raises(ConfigError, match="checkpoint_every_s=-1 is not allowed"):
        train_sb3("a2c", layout="short", seed=0, budget_steps=9, max_episode_steps=5,
                  checkpoint_every_s=-1)  # fmt: skip


def test_a_vector_env_steps_on_the_same_after_a_pickle_round_trip():
    """An SB3 checkpoint pickles its env; with copy=False the step's returns are views of the
    env's output blocks, which a pickle does not keep as views."""
    a = MazeVectorEnv(4, layout="tmaze", max_episode_steps=40, copy=False)
    a.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(25):
        a.step(rng.integers(0, 4, 4))
    b = pickle.loads(pickle.dumps(a))
    for _ in range(60):  # past the time limit: resets too
        act = rng.integers(0, 4, 4)
        sa, sb = a.step(act), b.step(act)
        for x, y in zip(sa[:4], sb[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(sa[4]["pose"], sb[4]["pose"])
        done = sa[2] | sa[3]
        if done.any():
            a.reset(options={"reset_mask": done})
            b.reset(options={"reset_mask": done})


BUDGET = 20_000  # ppo's 16 robots: 5 rollouts of 4 096 steps, about 60 episodes of 300


def test_a_stored_sb3_run_stopped_midway_resumes_from_its_last_checkpoint(tmp_path, monkeypatch):
    from soda_bench.experiments.running.runner import reproduce

    cfg = tiny(conditions="ppo", budget_steps=BUDGET, runs_per_gng=1, workers=1)
    clean = tmp_path / "clean"
    reproduce(cfg, clean, cache_dir=tmp_path / "c", progress=False, outputs=False)
    out = tmp_path / "out"
    monkeypatch.setattr(sb3_module, "CHECKPOINT_EVERY_S", 0.0)
    reproduce(cfg, out, cache_dir=tmp_path / "c", progress=False, outputs=False)
    assert rows(out) == rows(clean)  # committed as it went (a commit per rollout), the same
    with sqlite3.connect(out / DB_NAME) as c:  # back to the registration
        c.execute("DELETE FROM episodes")
        c.execute("UPDATE runs SET episodes_done = 0, checkpoint = NULL, finished = NULL")
    spec = plan(cfg)[0]
    with Store(out / DB_NAME) as s:
        name = f"gng-{spec.gng_seed}.npz"
        prototypes = gng_prototypes(s.artifact(name), name=name, store_path=s.path)
        reported = []
        play_batch(Batch(spec, prototypes, 0, None), reported.append)
        partial = [r for r in reported if not isinstance(r, int)]
        assert len(partial) >= 3 and all(not r.finished for r in partial)
        for r in partial[:2]:  # the driver committed two checkpoints, then the machine died
            s.commit_batch(spec.run_id, r.rows, r.checkpoint, r.episodes_done, finished=False,
                           steps_spent=r.steps_spent)  # fmt: skip
        assert s.run_state(spec.run_id)[0] == partial[1].episodes_done > 0
        from soda_bench.experiments.records.accounting import run_records

        s.set_steps_done(spec.run_id, partial[1].steps_spent + 500)  # it trained on, then died
        (rec,) = run_records(s, cfg)
        assert not rec.finished and rec.episodes == partial[1].episodes_done
        assert rec.steps_spent == partial[1].steps_spent + 500  # what it spent, not its last commit
    # Resumed, not redone: a run trained again from its seed would hand back episode 0 on,
    # which the store refuses (the batch must continue the run where it stands).
    reproduce(cfg, out, cache_dir=tmp_path / "c", progress=False, outputs=False)
    assert rows(out) == rows(clean)
    with Store(out / DB_NAME) as s:
        assert not s.run_state(spec.run_id)[1]  # a finished SB3 run keeps no checkpoint
    # A checkpoint taken before any episode ended (16 robots, 256 steps each) is resumed too.
    assert partial[0].episodes_done == 0 and not partial[0].rows
    with sqlite3.connect(out / DB_NAME) as c:
        c.execute("DELETE FROM episodes")
        c.execute(
            "UPDATE runs SET episodes_done = 0, checkpoint = ?, finished = NULL",
            (partial[0].checkpoint,),
        )
    resumed = tmp_path / "resumed-from"
    learn = sb3_module.learn_recorded

    def noting(model, budget, *, resume=None, **rest):  # in the worker: a file says how
        resumed.write_text("checkpoint" if resume is not None else "seed")
        return learn(model, budget, resume=resume, **rest)

    monkeypatch.setattr(sb3_module, "learn_recorded", noting)
    reproduce(cfg, out, cache_dir=tmp_path / "c", progress=False, outputs=False)
    assert resumed.read_text() == "checkpoint" and rows(out) == rows(clean)


def test_check_names_a_damaged_sb3_checkpoint_and_repair_redoes_the_run(tmp_path, monkeypatch):
    from soda_bench.experiments.records.check import check
    from soda_bench.experiments.running.runner import reproduce

    cfg = tiny(conditions="ppo", budget_steps=BUDGET, runs_per_gng=1, workers=1)
    out = tmp_path / "out"
    reproduce(cfg, out, cache_dir=tmp_path / "c", progress=False, outputs=False)
    clean = rows(out)
    spec = plan(cfg)[0]
    with sqlite3.connect(out / DB_NAME) as c:  # a run midway whose checkpoint is damaged
        c.execute("DELETE FROM episodes WHERE episode >= 5")
        c.execute(
            "UPDATE runs SET episodes_done = 5, checkpoint = ?, finished = NULL",
            (b"soda-bench sb3 checkpoint\nnot json\n",),
        )
    result = check(out)
    assert "its checkpoint cannot be read (its header is damaged" in result.bad_runs[spec.run_id]
    with pytest.raises(RunFailed, match=f"run {spec.run_id}: its checkpoint cannot be read"):
        reproduce(cfg, out, cache_dir=tmp_path / "c", progress=False, outputs=False)
    assert check(out, repair=True).repaired == [spec.run_id]
    reproduce(cfg, out, cache_dir=tmp_path / "c", progress=False, outputs=False)
    assert rows(out) == clean


@pytest.mark.parametrize("normalize", [True, "{'norm_obs': False, 'norm_reward': True}"])
def test_normalize_scales_what_the_agent_learns_from_not_the_episodes_returns(normalize):
    """The zoo's ``normalize``: SB3's VecNormalize between the env and the agent; the
    episodes' returns are still the env's reward rule (-1 a step, -5 a colliding one instead,
    0 the goal step)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from soda_bench.experiments.lineup.registry import bind
    from soda_bench.experiments.lineup.sb3 import build_model

    hp = {"n_envs": 16, "n_steps": 64, "normalize": normalize}
    run = train_sb3("stable_baselines3:PPO", layout="tmaze", seed=3, budget_steps=6_000,
                    max_episode_steps=100, hyperparameters=hp)  # fmt: skip
    assert run.episodes
    for e in run.episodes:
        want = -e["steps"] - 4 * e["collisions"] + (1 if e["success"] else 0)
        assert e["return"] == want
    entry = bind("stable_baselines3:PPO", layout="tmaze", hyperparameters=hp)
    model, env = build_model(entry, layout="tmaze", seed=0, max_episode_steps=50)
    norm = model.get_vec_normalize_env()
    assert isinstance(norm, VecNormalize) and norm.norm_obs == (normalize is True)
    assert norm.gamma == model.gamma  # the agent's, as the zoo sets it
    env.close()


@pytest.mark.parametrize(
    "value", ["yes", 3, {"norm_obs": "on"}, {"clip_obs": -1}, {"scale": True}, "{'x': 1}"]
)
def test_a_bad_normalize_is_refused_naming_it(value):
    from soda_bench.experiments.lineup.registry import bind

    with pytest.raises(ConfigError, match=r"normalize=.* is not allowed; use true, false or"):
        bind("stable_baselines3:PPO", layout="tmaze", hyperparameters={"normalize": value})
