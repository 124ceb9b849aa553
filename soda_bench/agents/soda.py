"""The SODA agent: GNG winner as state, A1 options (or A0 steps), SMDP Sarsa(λ) on top."""

from __future__ import annotations

import time
from typing import Any, Literal, cast

import numpy as np

from ..errors import ConfigError
from ..protocol import NUM_ACTIONS
from .bootstrap import A0Bootstrap, BootstrapConfig
from .checks import check_bool, check_int, shown
from .episode import EpisodeStats, EpisodeTrace
from .fast import CompiledLoops
from .fast_climb import ClimbArrays
from .features import FeatureMap
from .interface import AgentEnv, CompiledEnv
from .learned_hc import LearnedHCConfig, LearnedHillClimbing
from .options import OptionConfig, OptionRunner
from .rng import TieRng, stream_key
from .sarsa import SarsaConfig, SmdpSarsa

Condition = Literal["A0", "A1", "A2", "A1A0"]
CONDITIONS = ("A0", "A1")  # the paper's two: the experiment presets' agents
# Every SODA learner: the paper's two, learned hill-climbing (A2, :mod:`.learned_hc`) and A0
# bootstrapped from A1 (A1A0, :mod:`.bootstrap`).
LEARNERS = ("A0", "A1", "A2", "A1A0")
MAX_SEED = 2**63 - 1  # run seeds are 1000 * GNG seed + run: beyond int32, within SQLite's int64
MAX_COUNT = 2**62  # episodes and primitive steps a checkpoint may count: an int64, with room
# The Sarsa learner's tie-breaking stream is (seed, 1); A2's climbs (seed, 2), A1A0's A0 phase
# (seed, 3).
SARSA_STREAM = 1


def checkpoint_key(seed: int) -> int:
    """The RNG key in the checkpoint of the agent seeded ``seed``: whose checkpoint it is."""
    return stream_key([seed, SARSA_STREAM])


class SodaAgent:
    """One learner in one env.

    Args:
        env: an :class:`~soda_bench.agents.interface.AgentEnv` (scans in metres).
        features: the frozen GNG prototypes as a :class:`FeatureMap`.
        condition: ``"A1"`` (the four TF+HC options) or ``"A0"`` (one-step options).
        sarsa: learner settings (paper defaults).
        options: control-law settings.
        seed: seeds the env's starts (each episode's from (seed, episode)) and the learner's
            tie-breaking.
        compiled: run unrecorded episodes through the compiled loops of
            :mod:`soda_bench.agents.fast` (A2's: :mod:`soda_bench.agents.fast_climb`) when the
            env hands out a kernel (``env.kernel()``);
            they give the same results as the Python reference path, which runs otherwise
            (``False``, recorded episodes, envs without a kernel).
    """

    def __init__(
        self,
        env: AgentEnv,
        features: FeatureMap,
        *,
        condition: Condition = "A1",
        sarsa: SarsaConfig | None = None,
        options: OptionConfig | None = None,
        seed: int | None = None,
        compiled: bool = True,
        learned_hc: LearnedHCConfig | None = None,
        bootstrap: BootstrapConfig | None = None,
    ) -> None:
        if not isinstance(condition, str) or condition not in LEARNERS:
            raise ConfigError(f"condition={shown(condition)} is not allowed; use one of {LEARNERS}")
        if seed is not None:
            seed = check_int("seed", seed, lo=0, hi=MAX_SEED, what=" or None")
        if not isinstance(features, FeatureMap):
            raise ConfigError(f"features={shown(features)} is not allowed; use a FeatureMap")
        if sarsa is not None and not isinstance(sarsa, SarsaConfig):
            raise ConfigError(f"sarsa={shown(sarsa)} is not allowed; use a SarsaConfig or None")
        if options is not None and not isinstance(options, OptionConfig):
            raise ConfigError(
                f"options={shown(options)} is not allowed; use an OptionConfig or None"
            )
        compiled = check_bool("compiled", compiled)
        self.condition = condition
        self.features = features
        self.sarsa_config = sarsa or SarsaConfig()
        self.runner = OptionRunner(
            env, features, gamma=self.sarsa_config.gamma, config=options or OptionConfig()
        )
        self.seed = seed
        rng = TieRng(None if seed is None else [seed, SARSA_STREAM])
        self.learner = SmdpSarsa(features.n_units, NUM_ACTIONS, self.sarsa_config, rng=rng)
        self.episodes_done = 0
        self.steps_done = 0  # primitive steps over all episodes
        self.compiled = compiled
        self.env = env
        self._loops: CompiledLoops | None = None
        # A2's climbs: learned per distinctive state (its own tie-breaking stream); while the
        # compiled episodes run, their climbers live in _climb_arrays (see `climbing`).
        self._climbing: LearnedHillClimbing | None = None
        self._climb_arrays: ClimbArrays | None = None
        self._a2_warm = False
        if condition == "A2":
            for name, (value, paper) in self.runner.config.climb_off_paper().items():
                raise ConfigError(
                    f"options.{name}={value!r} is not allowed with condition A2: its climbs "
                    f"are its own (learned_hc), not the paper's hill-climbing; use {name}={paper!r}"
                )
            self._climbing = LearnedHillClimbing(
                features, learned_hc, rng=TieRng(None if seed is None else [seed, 2])
            )
        self.bootstrap: A0Bootstrap | None = None
        if condition == "A1A0":
            self.bootstrap = A0Bootstrap(
                self, bootstrap, rng=TieRng(None if seed is None else [seed, 3])
            )

    @property
    def Q(self) -> np.ndarray:
        return self.learner.Q

    @property
    def climbing(self) -> LearnedHillClimbing | None:
        """A2's learned climbs, up to date (None for the other learners). The compiled
        episodes keep the climbers as arrays; reading them here brings them back as the
        reference's objects, which the caller may change, so the arrays are rebuilt from them
        before the next compiled episode."""
        if self._climb_arrays is not None:
            self._climb_arrays.store()
            self._climb_arrays = None
        return self._climbing

    def episode_seed(self, episode: int) -> int | None:
        """The env seed of an episode: a function of (seed, episode) alone, so that a run
        resumed from a checkpoint starts its episodes exactly as an uninterrupted one."""
        if self.seed is None:
            return None
        return int(np.random.SeedSequence([self.seed, episode]).generate_state(1)[0])

    def state_dict(self) -> dict[str, Any]:
        """Everything that carries over between episodes (traces are cleared at each start);
        A2 and A1A0 add their learners' state under ``extra`` (``meta``: JSON-able values,
        ``arrays``: named arrays)."""
        state: dict[str, Any] = {
            "Q": self.learner.Q.copy(),
            "rng": self.learner.rng.get_state(),
            "episodes_done": self.episodes_done,
            "steps_done": self.steps_done,
        }
        if self._climb_arrays is not None:  # reading them changes nothing: the arrays stay
            self._climb_arrays.store()
        part = self._climbing or self.bootstrap
        if part is not None:
            state["extra"] = part.state_dict()
        carried = getattr(self.env, "carry_state", None)
        env_state = carried() if carried is not None else None
        if env_state is not None:  # the env's robot drifts between episodes: it resumes too
            state["env"] = env_state
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output (a checkpoint). Everything is checked before
        anything changes: a damaged or foreign checkpoint raises ConfigError saying what is
        wrong, and leaves the agent as it was (the caller names the run and the store)."""
        if not isinstance(state, dict):
            raise ConfigError(f"checkpoint is {type(state).__name__}, not a dict of agent state")
        known = {"Q", "rng", "episodes_done", "steps_done", "extra", "env"}
        missing = sorted({"Q", "rng", "episodes_done"} - set(state))
        unknown = sorted(set(state) - known, key=str)
        if missing or unknown:
            raise ConfigError(
                f"checkpoint has keys {sorted(state, key=str)}; an agent's are {sorted(known)} "
                "(steps_done optional): a checkpoint of another soda_bench version?"
            )
        want = self.learner.Q.shape
        Q = state["Q"]
        if not isinstance(Q, np.ndarray) or Q.dtype.kind != "f" or Q.shape != want:
            got = f"{Q.dtype} {Q.shape}" if isinstance(Q, np.ndarray) else type(Q).__name__
            raise ConfigError(
                f"checkpoint Q is {got}; this agent's is float64 {want} (units x options): "
                "a checkpoint of another GNG?"
            )
        if not np.isfinite(Q).all():
            raise ConfigError(f"checkpoint Q holds {int((~np.isfinite(Q)).sum())} NaN/inf values")
        rng = TieRng.checked_state(state["rng"])
        done = check_int("checkpoint episodes_done", state["episodes_done"], lo=0, hi=MAX_COUNT)
        steps = check_int("checkpoint steps_done", state.get("steps_done", 0), lo=0, hi=MAX_COUNT)
        loader = getattr(self.env, "load_carry_state", None)
        if "env" in state and loader is None:
            raise ConfigError(
                "checkpoint carries an env's state (a drifting robot) that this agent's env "
                "cannot take: a checkpoint of another task?"
            )
        part = self.climbing or self.bootstrap
        if (part is not None) != ("extra" in state):
            raise ConfigError(
                f"checkpoint {'lacks' if part is not None else 'has'} the state of the "
                f"{self.condition} learner's own parts: a checkpoint of another condition?"
            )
        if part is not None:
            try:
                part.load_state_dict(state["extra"])
            except (KeyError, TypeError, ValueError) as err:
                raise ConfigError(
                    f"checkpoint's {self.condition} state is damaged ({type(err).__name__}: {err})"
                ) from None
        if loader is not None and "env" in state:
            loader(state["env"])  # it checks its values before it changes anything
        self.learner.Q[:] = Q
        self.learner.rng.state[:] = rng
        self.episodes_done = done
        self.steps_done = steps

    def run_episode(self, *, record: bool = False) -> tuple[EpisodeStats, EpisodeTrace | None]:
        """Run and learn from one episode; optionally record its decisions and path."""
        if self.bootstrap is not None:
            return self.bootstrap.run_episode(record=record)
        return self._run_episode(self.condition, record=record)

    def _run_episode(
        self, condition: str, *, record: bool = False
    ) -> tuple[EpisodeStats, EpisodeTrace | None]:
        """One episode of ``condition``'s options: compiled where it can be (A0, A1, A2 on an
        env with a kernel; A1A0's A1 episodes come here too), else the Python reference."""
        kernel = getattr(self.env, "kernel", None)
        fast = condition in (*CONDITIONS, "A2") and self.compiled and not record
        if fast and kernel is not None and kernel() is not None:
            return self._run_episode_compiled(condition), None
        return self._run_episode_python(condition, record)

    def _run_episode_compiled(self, condition: str) -> EpisodeStats:
        """:meth:`_run_episode_python` with the primitive steps, the options and the learning in
        compiled code: one call per episode (and one for an initial hill-climb)."""
        # The env handed out its kernel (see _run_episode).
        runner, learner, env = self.runner, self.learner, cast(CompiledEnv, self.env)
        robot = env.kernel()
        assert robot is not None  # _run_episode saw one
        loops = self._loops
        if loops is None or loops.robot.state is not robot.state:  # kept: its pose cache
            loops = self._loops = CompiledLoops(
                robot,
                self.features.Wt,
                half_z=self.features.half_z,
                config=runner.config,
                gamma=runner.gamma,
            )
            loops.warm_up()  # compiles (or loads) the loops before an episode's clock starts
        climbs = self._a2_arrays(loops) if condition == "A2" else None
        t0 = time.perf_counter()
        s = runner.reset(seed=self.episode_seed(self.episodes_done))
        loops.load_scan()
        env_steps, max_steps = env.steps, env.max_episode_steps
        steps = collisions = decisions = 0
        ret = 0.0
        terminated = truncated = False
        if runner.config.initial_hill_climb:
            res = loops.option(-1, env_steps, max_steps)
            env_steps += res.tau
            steps, ret, collisions = res.tau, res.rho, res.collisions
            terminated, truncated = res.terminated, res.truncated
            s = res.winner
        if not (terminated or truncated):
            if climbs is not None:
                n, ret, decisions, hits, terminated, truncated = climbs.episode(
                    loops, learner, s, env_steps, max_steps, ret
                )
            else:
                n, ret, decisions, hits, terminated, truncated = loops.episode(
                    condition, learner, s, env_steps, max_steps, ret
                )
            env_steps += n
            steps += n
            collisions += hits
        env.advance(env_steps - env.steps)
        runner.x = loops.x.copy()
        runner.pose = getattr(env, "pose", None)
        return self._finish_episode(t0, ret, steps, decisions, collisions, terminated, truncated)

    def _a2_arrays(self, loops: CompiledLoops) -> ClimbArrays:
        """The climbers as the compiled A2 episode takes them (built from the reference's when
        they were read or changed there; compiled on first use, before any episode's clock)."""
        if self._climb_arrays is None:
            assert self._climbing is not None  # an A2 agent has its climbs
            self._climb_arrays = ClimbArrays(self._climbing, hc_max_steps=loops.config.hc_max_steps)
            if not self._a2_warm:
                self._climb_arrays.warm_up(loops)
                self._a2_warm = True
        return self._climb_arrays

    def _finish_episode(
        self,
        t0: float,
        ret: float,
        steps: int,
        decisions: int,
        collisions: int,
        terminated: bool,
        truncated: bool,
    ) -> EpisodeStats:
        stats = EpisodeStats(
            episode=self.episodes_done,
            return_=ret,
            steps=steps,
            decisions=decisions,
            collisions=collisions,
            success=terminated,
            truncated=truncated and not terminated,
            wall_time=time.perf_counter() - t0,
        )
        self.episodes_done += 1
        self.steps_done += steps
        if self._climbing is not None:  # its episode count and rate, never in the arrays
            self._climbing.episode_ended(stats.success)
        return stats

    def _run_episode_python(
        self, condition: str, record: bool
    ) -> tuple[EpisodeStats, EpisodeTrace | None]:
        """The readable reference: control laws and learner in plain Python, step by step."""
        t0 = time.perf_counter()
        runner, learner = self.runner, self.learner
        s = runner.reset(seed=self.episode_seed(self.episodes_done))
        trace = EpisodeTrace(path=[runner.pose]) if record else None
        steps = collisions = decisions = 0
        ret = 0.0
        terminated = truncated = False
        if runner.config.initial_hill_climb:
            res = runner.hill_climb()
            steps, ret, collisions = res.tau, res.rho, res.collisions
            terminated, truncated = res.terminated, res.truncated
            s = res.winner
            if trace is not None:
                trace.path += res.poses
                trace.actions += res.actions
        o = None if terminated or truncated else learner.begin_episode(s)
        while o is not None:
            pose = runner.pose
            if condition == "A2":
                assert self.climbing is not None  # an A2 agent has its climbs
                res = runner.option(o, climb=self.climbing.climb)
            else:
                res = runner.run(condition, o)
            decisions += 1
            steps += res.tau
            ret += res.rho
            collisions += res.collisions
            terminated, truncated = res.terminated, res.truncated
            if trace is not None:
                trace.decisions.append(
                    {
                        "state": s,
                        "option": o,
                        "tau": res.tau,
                        "rho": res.rho,
                        "reason": res.reason,
                        "tf_reason": res.tf_reason,
                        "tf_tau": res.tf_tau,
                        "learned_tau": res.learned_tau,
                        "pose": pose,
                        "next_state": res.winner,
                    }
                )
                trace.path += res.poses
                trace.actions += res.actions
            o = learner.update(
                s, o, res.rho, res.tau, res.winner, terminated=terminated, truncated=truncated
            )
            s = res.winner
        stats = self._finish_episode(t0, ret, steps, decisions, collisions, terminated, truncated)
        return stats, trace
