"""Experiments as typed configs: presets, TOML/YAML files and ``field=value`` overrides.

Every value is validated in :meth:`ExperimentConfig.__post_init__` (and the nested configs'
own), before anything runs; a bad one raises :class:`~soda_bench.errors.ConfigError` naming the
field, the value and what is allowed. A bad file (missing, binary, not TOML/YAML, a key set
twice, the wrong shape) raises ConfigError naming the file.

Values have two sources, converted differently before that one validation:

* the command line (``--set FIELD=VALUE``): text, parsed as the field's type (``"12"`` for an
  integer, ``"0.1"`` for a number, ``true``/``false``, ``A0,A1`` for a list);
* files and stored JSON: already typed, and taken only as the field's type (``episodes =
  "12"`` or ``episodes = 12.0`` in a file is refused, as is ``true`` for a number).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import numbers
import re
import types
import typing
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from ...agents.bootstrap import BootstrapConfig
from ...agents.checks import check_int, check_layout, shown
from ...agents.learned_hc import LearnedHCConfig
from ...agents.options import OptionConfig
from ...agents.sarsa import SarsaConfig
from ...agents.soda import CONDITIONS
from ...envs.challenge import ChallengeSpec, challenge_spec
from ...envs.config import DYNAMICS, MAX_EPISODE_STEPS, MazeConfig
from ...errors import ConfigError, StoreError
from ...yaml_strict import load_yaml_strict, read_bounded, yaml_error
from ..lineup import registry
from ..lineup.zoo import (
    BASELINES_RELEASE,
    MAX_SB3_SEED,
    SB3_AGENTS,
    check_release,
    hyperparams,
    sb3_env_id,
)

BACKENDS = ("local", "ray")
GNG_CONFIGS = ("literal", "calibrated")

# Bounds on counts: far beyond any real experiment, low enough that no counter, seed or
# SQLite integer overflows and that a typo (an extra zero or six) is caught before it runs.
MAX_BUDGET_STEPS = 10**12
MAX_RUNS = 1_000_000  # total runs of a config: the runner plans them all up front
# Run r of GNG g has seed 1000 * g + r: more runs per GNG would share seeds across GNGs.
MAX_RUNS_PER_GNG = 1000
MAX_WORKERS = 4096
MAX_VIDEO_FRAMES = 100_000
MAX_NAME_LENGTH = 200


@dataclass(frozen=True)
class ExperimentConfig:
    """The paper's experiment (spec §6) and its smaller siblings.

    Runs are (condition, GNG seed, run index); each GNG is trained on its own seeded random
    walk of ``gng_steps`` steps and shared by the ``runs_per_gng`` runs of every condition.
    A condition is an agent name (:mod:`.registry`): SODA's A0 and A1, a shipped SB3 baseline,
    or an agent given by import path or entry point, whose keyword arguments are its entry in
    ``hyperparams``.
    """

    name: str = "custom"
    layout: str = "tmaze"
    gng_config: str = "calibrated"
    n_gngs: int = 10
    gng_steps: int = 500_000
    # Steps between restarts of the GNG's random walk at a uniformly drawn free pose; 0: one
    # continuous walk from the start, as in the paper (the ablation in docs/paper.md restarts
    # it, so that the GNG does not depend on where one walk happened to go).
    gng_restart_every: int = 0
    runs_per_gng: int = 12
    episodes: int = 5000
    conditions: tuple[str, ...] = CONDITIONS
    max_episode_steps: int = MAX_EPISODE_STEPS
    seed: int = 0  # GNG g has seed seed + g; run r of GNG g has seed 1000 * (seed + g) + r
    sarsa: SarsaConfig = field(default_factory=SarsaConfig)
    options: OptionConfig = field(default_factory=OptionConfig)
    # The settings of the paper's future-work learners (A2, A1A0; docs/agent.md).
    learned_hc: LearnedHCConfig = field(default_factory=LearnedHCConfig)
    bootstrap: BootstrapConfig = field(default_factory=BootstrapConfig)
    checkpoint_every: int = 25  # episodes between checkpoints of an agent run
    workers: int = 0  # 0: one per CPU core
    backend: str = "local"
    video_frames: int = 400  # frames of the learned-A1 video (0: no video)
    # Primitive steps per run (0: no step budget). Required for stable-baselines3 agents; a
    # SODA run then also stops at the first episode end past it, so budgets are equal.
    budget_steps: int = 0
    # Agent name -> hyperparameters, for agents given by import path or entry point (the
    # shipped baselines' are in baselines/); results depend on them, so they are part of the
    # config (and its hash) rather than a file path that only the driver's machine has.
    hyperparams: dict[str, dict[str, Any]] = field(default_factory=dict)
    # The release of baselines/ the shipped SB3 agents read their settings from (zoo.RELEASES):
    # the newest by default; a config stored before releases existed reads release 1. It is
    # hashed through the entries it gives (``baselines`` in hashed_fields), not as a number.
    baselines_release: int = BASELINES_RELEASE
    # The real-world challenge every run and the GNG's walk play under (docs/robustness.md):
    # none (the exact world), a level (--set challenge=medium) or a table of its fields.
    challenge: ChallengeSpec = field(default_factory=ChallengeSpec)
    # The robot's dynamics (docs/physics.md): "kinematic" (the paper's exact lattice) or
    # "physics" (MuJoCo's wheels), with physics mode's substeps, settle and wheel drive
    # (MazeConfig's).
    dynamics: str = "kinematic"
    physics_substeps: int = 20
    physics_settle: int = 0
    physics_drive: str = "direct"

    def __hash__(self) -> int:  # the dict field: hash what the config says, as JSON
        return hash(self.to_json())

    def __post_init__(self) -> None:
        # The one place every value is checked; numpy integers are stored as ints, so that
        # to_json and config_hash see one spelling of each value.
        def setf(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        if isinstance(self.layout, Path):
            setf("layout", str(self.layout))
        n = self.name
        if (
            not isinstance(n, str)
            or not n.strip()
            or len(n) > MAX_NAME_LENGTH
            or any(not c.isprintable() for c in n)
        ):
            raise ConfigError(
                f"name={shown(n)} is not allowed; use a one-line string of 1 to {MAX_NAME_LENGTH} "
                "printable characters"
            )
        for name in ("n_gngs", "gng_steps", "episodes", "max_episode_steps", "checkpoint_every"):
            setf(name, check_int(name, getattr(self, name), lo=1))
        setf(
            "runs_per_gng",
            check_int(
                "runs_per_gng",
                self.runs_per_gng,
                lo=1,
                hi=MAX_RUNS_PER_GNG,
                what=" (run seeds are 1000 * GNG seed + run)",
            ),
        )
        setf("seed", check_int("seed", self.seed, lo=0))
        setf(
            "gng_restart_every",
            check_int(
                "gng_restart_every",
                self.gng_restart_every,
                lo=0,
                what=" (0: one walk, as the paper)",
            ),
        )
        setf(
            "workers",
            check_int("workers", self.workers, lo=0, hi=MAX_WORKERS, what=" (0: all cores)"),
        )
        setf(
            "video_frames",
            check_int(
                "video_frames", self.video_frames, lo=0, hi=MAX_VIDEO_FRAMES, what=" (0: none)"
            ),
        )
        setf(
            "budget_steps",
            check_int(
                "budget_steps", self.budget_steps, lo=0, hi=MAX_BUDGET_STEPS, what=" (0: none)"
            ),
        )
        for name, allowed in (("gng_config", GNG_CONFIGS), ("backend", BACKENDS)):
            v = getattr(self, name)
            if not isinstance(v, str) or v not in allowed:
                raise ConfigError(f"{name}={shown(v)} is not allowed; use one of {allowed}")
        if not isinstance(self.challenge, ChallengeSpec):  # a level's name or a mapping
            setf("challenge", challenge_spec(self.challenge))
        for name, kind in (
            ("sarsa", SarsaConfig),
            ("options", OptionConfig),
            ("learned_hc", LearnedHCConfig),
            ("bootstrap", BootstrapConfig),
        ):
            value = getattr(self, name)
            if not isinstance(value, kind):
                article = "an" if kind.__name__[0] in "AEIOU" else "a"
                raise ConfigError(
                    f"{name}={shown(value)} is not allowed; use {article} {kind.__name__}"
                )
        conds = self.conditions
        if not isinstance(conds, (tuple, list)) or not conds:
            raise ConfigError(
                f"conditions={shown(conds)} is not allowed; use a list of distinct agent names: "
                f"{registry.known_names()}"
            )
        try:  # each check names the bad agent and what an agent name may be
            entries = [registry.resolve(c) for c in conds]
        except ConfigError as err:
            raise ConfigError(f"conditions={shown(conds)} is not allowed: {err}") from None
        conds = tuple(e.name for e in entries)
        if len(set(conds)) != len(conds):
            raise ConfigError(
                f"conditions={shown(self.conditions)} is not allowed; use a list of distinct "
                "agent names (each is run once per GNG and run index)"
            )
        setf("conditions", conds)
        for name, (value, paper) in self.options.climb_off_paper().items():
            if "A2" in conds:
                raise ConfigError(
                    f"options.{name}={value!r} is not allowed with agent A2: its climbs are "
                    "its own (learned_hc), not the paper's hill-climbing; run A2 with "
                    f"options.{name}={paper!r}"
                )
        check_release(self.baselines_release)
        self._check_hyperparams(entries)
        total = self.n_gngs * self.runs_per_gng * len(conds)
        if total > MAX_RUNS:
            raise ConfigError(
                f"n_gngs={self.n_gngs} x runs_per_gng={self.runs_per_gng} x {len(conds)} "
                f"conditions = {total} runs is not allowed; at most {MAX_RUNS}"
            )
        others = [e.name for e in entries if e.one_batch]
        if self.budget_steps == 0 and others:
            raise ConfigError(
                f"stable-baselines3 and plugin agents ({', '.join(others)}) need a primitive-step "
                "budget: set budget_steps (e.g. --set budget_steps=2000000); SODA runs then get "
                "the same budget"
            )
        last_seed = self.run_seed(self.seed + self.n_gngs - 1, self.runs_per_gng - 1)
        if last_seed > MAX_SB3_SEED and others:
            raise ConfigError(
                f"seed={self.seed} is not allowed with stable-baselines3 or plugin agents: the "
                f"last run's seed would be {last_seed}, and they take seeds up to {MAX_SB3_SEED}"
            )
        if not isinstance(self.layout, str):  # stored as text: the config is JSON
            raise ConfigError(
                f"layout={shown(self.layout)} is not allowed; use a shipped layout name, a layout "
                "file or layout text"
            )
        maze = check_layout(self.layout)
        if not isinstance(self.dynamics, str) or self.dynamics not in DYNAMICS:
            raise ConfigError(
                f"dynamics={shown(self.dynamics)} is not allowed; use one of {DYNAMICS}"
            )
        if self.dynamics == "kinematic":
            for name in ("physics_substeps", "physics_settle", "physics_drive"):
                if getattr(self, name) != self.__dataclass_fields__[name].default:
                    raise ConfigError(
                        f"{name}={shown(getattr(self, name))} is not allowed with dynamics="
                        f"'kinematic': it is a physics setting; set dynamics=physics too"
                    )
        if self.task_settings():  # the task's own checks (substeps, settle, a perturbed robot)
            self.maze_config(maze)
        for e in entries:
            if e.kind == "sb3" and not e.imported:  # a missing entry fails here, not later
                hyperparams(e.name, sb3_env_id(self.layout), release=self.baselines_release)

    def _check_hyperparams(self, entries: list[registry.AgentEntry]) -> None:
        table = self.hyperparams
        if not isinstance(table, dict) or not all(isinstance(k, str) for k in table):
            raise ConfigError(
                f"hyperparams={shown(table)} is not allowed; use a mapping of agent names to "
                "their hyperparameters"
            )
        imported = {e.name: e for e in entries if e.imported}
        clean: dict[str, dict[str, Any]] = {}
        for name, params in table.items():
            agent = registry.canonical(name)
            if agent not in imported:
                why = (
                    "its hyperparameters are in baselines/ (see baselines/README.md)"
                    if agent in self.conditions
                    else "it is not one of the conditions"
                )
                raise ConfigError(
                    f"hyperparams[{name!r}] is not allowed: {why}; hyperparams are for agents "
                    f"given by import path or entry point ({sorted(imported) or 'none here'})"
                )
            params = registry.check_hyperparams(imported[agent], params)
            try:  # stored as JSON: the values must survive it unchanged
                same = json.loads(json.dumps(params)) == params
            except (TypeError, ValueError):
                same = False
            if not same:
                raise ConfigError(
                    f"hyperparams[{name!r}]={shown(params)} is not allowed; use values that "
                    "JSON holds (numbers, strings, booleans, null, lists and mappings)"
                )
            clean[agent] = params
        object.__setattr__(self, "hyperparams", clean)

    # ------------------------------------------------------------------ derived
    def maze_config(self, layout: Any = None) -> MazeConfig:
        """The task every run of this experiment (and the GNG's walk) plays: its layout (or
        ``layout``, an already loaded one) under its challenge and dynamics."""
        return MazeConfig(layout=self.layout if layout is None else layout, **self.task_settings())

    def task_settings(self) -> dict[str, Any]:
        """The task's settings beyond its layout, as MazeEnv's keywords, those off their
        defaults only (an exact kinematic experiment has none): what every agent's env and the
        GNG's walk are built with."""
        out: dict[str, Any] = {"challenge": self.challenge} if self.challenge.active else {}
        return {**out, **self.physics_settings()}

    def other_world(self) -> str | None:
        """What makes this experiment's robot other than the exact lattice's ("MuJoCo's
        dynamics", "the challenge medium", both), or None in the exact world: where results
        the lattice alone fixes (the A0 optimum) are a reference, not this robot's."""
        parts = []
        if self.dynamics != "kinematic":
            parts.append("MuJoCo's dynamics")
        if self.challenge.active:
            parts.append(f"the challenge {self.challenge.describe()}")
        return " and ".join(parts) or None

    def physics_settings(self) -> dict[str, Any]:
        """:meth:`task_settings` but the challenge: the dynamics, in physics mode only."""
        if self.dynamics == "kinematic":
            return {}
        out = {"dynamics": self.dynamics, "physics_substeps": self.physics_substeps}
        if self.physics_settle:
            out["physics_settle"] = self.physics_settle
        if self.physics_drive != "direct":
            out["physics_drive"] = self.physics_drive
        return out

    def gng_seeds(self) -> list[int]:
        return [self.seed + g for g in range(self.n_gngs)]

    def run_seed(self, gng_seed: int, run: int) -> int:
        return 1000 * gng_seed + run

    def hashed_fields(self) -> dict[str, Any]:
        """Everything that changes results, as :meth:`config_hash` hashes it: not the name,
        workers, backend, video or checkpoint interval; the layout by its content, not its name
        or path; the shipped SB3 baselines' entries in ``baselines/`` (a new entry must not
        resume an old run)."""
        data = asdict(self)
        for k in UNHASHED_FIELDS:
            data.pop(k)
        for k, default in DEFAULTS_UNHASHED.items():  # fields newer than stores made before
            if data[k] == default:
                data.pop(k)
        for k, newer in NESTED_DEFAULTS_UNHASHED.items():
            for name, default in newer.items():
                if k in data and data[k].get(name) == default:
                    data[k].pop(name)
        for k, users in AGENT_SECTIONS.items():  # a learner's settings, where it is not run
            if k in data and not users & set(self.conditions):
                data.pop(k)
        data["layout"] = check_layout(self.layout).to_text()
        env_id = sb3_env_id(self.layout)
        data.pop("baselines_release")  # hashed as the entries it gives, below
        shipped = {
            c: hyperparams(c, env_id, release=self.baselines_release)
            for c in self.conditions
            if c in SB3_AGENTS
        }
        if shipped:  # only then: the hashes of other experiments stay what they were
            data["baselines"] = shipped
        return data

    def config_hash(self) -> str:
        """Hash of :meth:`hashed_fields`: two configs with one hash make the same results."""
        return _hash(self.hashed_fields())

    def for_conditions(self, conditions: tuple[str, ...]) -> ExperimentConfig:
        """This experiment with only ``conditions`` (and only their hyperparameters). A run's
        episodes depend on its own agent and the shared fields, never on which other agents
        the experiment has (run seeds are 1000 * GNG seed + run whatever the agents), so the
        runs of one agent may move between experiments that agree on this."""
        conds = tuple(registry.canonical(c) for c in conditions)
        table = {k: v for k, v in self.hyperparams.items() if k in conds}
        return replace(self, conditions=conds, hyperparams=table)

    def run_fields(self, condition: str) -> dict[str, Any]:
        """What the runs of ``condition`` depend on: :meth:`hashed_fields` of
        :meth:`for_conditions` of that agent, without the design's size (``n_gngs``,
        ``runs_per_gng`` decide which runs there are, not what a run does)."""
        data = self.for_conditions((condition,)).hashed_fields()
        for k in DESIGN_SIZE_FIELDS:
            data.pop(k)
        return data

    def run_key(self, condition: str) -> str:
        """Hash of :meth:`run_fields`: runs of ``condition`` with one run key and one (GNG seed,
        run index) have the same episodes, whichever experiment they were run in."""
        return _hash(self.run_fields(condition))

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    def total_runs(self) -> int:
        return self.n_gngs * self.runs_per_gng * len(self.conditions)


# Fields that change no result, left out of the config hash.
UNHASHED_FIELDS = ("name", "workers", "backend", "video_frames", "checkpoint_every")
# Fields added after stores were made: left out of the hash at their default, so that those
# stores (whose configs lack them) keep their hash.
DEFAULTS_UNHASHED: dict[str, Any] = {
    "gng_restart_every": 0,
    "challenge": asdict(ChallengeSpec()),
    "dynamics": "kinematic",
    "physics_substeps": 20,
    "physics_settle": 0,
    "physics_drive": "direct",
    # The learners' settings as their defaults stood when stores began to hold them: frozen
    # here, not read from the dataclasses, so that a later change of a default (a name that
    # gives the measured best) moves no existing store's hash.
    "learned_hc": {
        "gain": 100.0, "local_scans": 600, "local_units": 8, "local_passes": 10, "alpha": 0.1,
        "epsilon": 0.02, "trust_updates": 300, "window": 5, "misses": 2, "margin": 0.02,
        "retry_after": 5, "learned_window": 25, "learned_level": 0.9, "fallback_level": 0.0,
        "fallbacks": 0, "finish": "none", "judge": "peak", "policy": "worth", "context": "none",
        "settle": 0, "give_up": 0, "memory": 16, "tolerance": 0.0,
    },
    "bootstrap": {
        "learned_window": 25, "learned_level": 0.9, "demos": 3, "epsilon": 0.0,
        "deviation": 1.0, "fallback_window": 50, "fallback_level": 0.5, "shorten_every": 0,
        "pair_turns": 0, "try_backoff": False,
    },
}  # fmt: skip
# The settings of one learner, read by no other agent: hashed only in an experiment that runs
# it, so that a change of its defaults moves no other experiment's hash or run key.
AGENT_SECTIONS: dict[str, set[str]] = {"learned_hc": {"A2"}, "bootstrap": {"A1A0"}}
# Settings added to those fields later still: left out at their default, so that stores made
# with the field off its default (e.g. learned_hc.finish=probe) keep their hash too.
NESTED_DEFAULTS_UNHASHED: dict[str, dict[str, Any]] = {
    "learned_hc": {
        "judge": "peak",
        "policy": "worth",
        "context": "none",
        "settle": 0,
        "give_up": 0,
        "fallbacks": 0,
        "memory": 16,
        "tolerance": 0.0,
    },
    "bootstrap": {"pair_turns": 0, "try_backoff": False},
    "options": {"hc_margin": 0.0, "hc_rule": "steepest"},
    # the robot's perturbations (physics only), newer than the noise
    "challenge": {
        "wheel_radius": 0.0,
        "wheel_friction": 0.0,
        "chassis_mass": 0.0,
        "actuator_gain": 0.0,
        "perturb": "uniform",
    },
}
# Fields that decide which runs an experiment has, not what any run does.
DESIGN_SIZE_FIELDS = ("n_gngs", "runs_per_gng")


def _hash(data: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def _differences(a: Any, b: Any, key: str) -> list[tuple[str, Any, Any]]:
    """(dotted field, a's value, b's value) wherever ``a`` and ``b`` differ; mappings are
    compared key by key, anything else (a key only one side has included) as a whole."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            sub = f"{key}.{k}" if key else str(k)
            if k not in a or k not in b:
                out.append((sub, a.get(k, "(unset)"), b.get(k, "(unset)")))
            else:
                out += _differences(a[k], b[k], sub)
        return out
    return [] if a == b else [(key, a, b)]


def field_differences(
    a: dict[str, Any], b: dict[str, Any], *, layouts: tuple[str, str] = ("", ""), limit: int = 6
) -> list[str]:
    """Where two :meth:`~ExperimentConfig.hashed_fields` (or ``run_fields``) differ, as
    ``"field: A vs B"`` texts: dotted names for nested fields, ``baselines.AGENT.KEY`` for a
    shipped baseline's entry, the maze by the names in ``layouts`` (its text is long); at most
    ``limit``, then a count of the rest."""
    out = []
    for key, va, vb in _differences(a, b, ""):
        if key == "layout":
            out.append(
                f"layout (the maze): {shown(layouts[0])} vs {shown(layouts[1])}, not the same"
            )
        else:
            out.append(f"{key}: {shown(va)} vs {shown(vb)}")
    if len(out) > limit:
        out = [*out[:limit], f"and {len(out) - limit} more"]
    return out


def config_differences(a: ExperimentConfig, b: ExperimentConfig, *, limit: int = 6) -> list[str]:
    """The result-changing fields where ``a`` and ``b`` differ (:func:`field_differences`)."""
    return field_differences(
        a.hashed_fields(), b.hashed_fields(), layouts=(a.layout, b.layout), limit=limit
    )


PRESETS: dict[str, ExperimentConfig] = {
    # CI: the whole pipeline on a toy budget, well under a minute.
    "smoke": ExperimentConfig(
        name="smoke",
        n_gngs=1,
        gng_steps=20_000,
        runs_per_gng=2,
        episodes=4,
        max_episode_steps=1500,
        video_frames=40,
    ),
    # The README's main command: at most 10 minutes on 2 cores from a fresh clone, install
    # included, with A1's 95% interval above A0's. A1 agents learn the T-maze after 300-450
    # episodes (docs/agent.md); A0 agents take thousands.
    "demo": ExperimentConfig(name="demo", n_gngs=2, runs_per_gng=4, episodes=500),
    # A few minutes on 2 cores (docs/experiments.md has the measured time).
    "quick": ExperimentConfig(name="quick", n_gngs=2, runs_per_gng=3, episodes=500),
    # The paper: 10 GNGs x 12 runs x 5000 episodes x {A0, A1}.
    "paper": ExperimentConfig(name="paper"),
    "paper-literal": ExperimentConfig(name="paper-literal", gng_config="literal"),
    # Issue 32's published physics design (docs/physics.md): A0 and A1 on 5 GNGs (walked in
    # physics) x 2 runs x 2000 episodes, on the robot whose step converges (the geared drive at
    # its fast setting), sensing at rest; and its kinematic twin, the same seeds and design on
    # the paper's lattice. About 40 min a physics run while it has not learned.
    "physics": ExperimentConfig(
        name="physics",
        n_gngs=5,
        runs_per_gng=2,
        episodes=2000,
        dynamics="physics",
        physics_drive="geared",
        physics_substeps=10,
        physics_settle=1,
    ),
    "physics-twin": ExperimentConfig(name="physics-twin", n_gngs=5, runs_per_gng=2, episodes=2000),
}


def physics_words(settings: Mapping[str, Any]) -> str:
    """ "20 substeps, settle 1, geared drive" of physics settings (a stored config's fields,
    or :meth:`ExperimentConfig.physics_settings`); "" in the kinematic world."""
    if settings.get("dynamics", "kinematic") == "kinematic":
        return ""
    settle = settings.get("physics_settle", 0)
    drive = settings.get("physics_drive", "direct")
    words = f"{settings.get('physics_substeps', 20)} substeps"
    return (
        words
        + (f", settle {settle}" if settle else "")
        + (f", {drive} drive" if drive != "direct" else "")
    )


def preset(name: str) -> ExperimentConfig:
    if not isinstance(name, str) or name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; use one of {sorted(PRESETS)}")
    return PRESETS[name]


# ---------------------------------------------------------------------- overrides and files
# ASCII digits only: Python's int() and float() also take other scripts' digits ("１２"), which
# no config file means.
_INT_TEXT = re.compile(r"[+-]?[0-9]+(_[0-9]+)*")
_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def _type_name(value: Any) -> str:
    if value is None:
        return "null"
    return {bool: "a boolean", int: "an integer", float: "a float", str: "a string"}.get(
        type(value), f"a {type(value).__name__}"
    )


def _coerce(value: Any, typ: Any, where: str, *, text: bool) -> Any:
    """``value`` as the field's type: parsed if it is command-line text (``text`` and a
    string), else taken only if it already is of that type (a file's or stored JSON's value).
    Only the type is checked here; the dataclasses check the values."""
    origin = typing.get_origin(typ)
    if isinstance(typ, type) and dataclasses.is_dataclass(typ):
        if isinstance(value, typ):
            return value
        if typ is ChallengeSpec and isinstance(value, str):  # a level: challenge=medium
            return challenge_spec(value.strip() if text else value)
        known = ", ".join(f"{where}.{f.name}" for f in fields(typ))
        raise ConfigError(
            f"{where}={shown(value)} is not allowed: {where} is a table of fields ({known})"
        )
    if origin is dict:  # hyperparams: a table in a file; not command-line text
        if text and isinstance(value, str):
            raise ConfigError(
                f"{where} cannot be set with --set; give --hyperparams FILE, or a {where} "
                "table in a config file"
            )
        if not isinstance(value, dict):
            raise ConfigError(f"{where}={shown(value)} is not allowed; use a table (a mapping)")
        return value
    if origin is tuple:
        if isinstance(value, str):  # "A0,A1" (also accepted from a file: a list in one string)
            value = [v.strip() for v in value.split(",") if v.strip()]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}={shown(value)} is not allowed; use a list")
        (item,) = {a for a in typing.get_args(typ) if a is not Ellipsis}
        if item is str and not all(isinstance(v, str) for v in value):
            raise ConfigError(f"{where}={shown(value)} is not allowed; use a list of strings")
        return tuple(_coerce(v, item, where, text=text) for v in value)
    if origin is typing.Literal:
        allowed = typing.get_args(typ)
        if value not in allowed or not isinstance(value, type(allowed[0])):
            raise ConfigError(f"{where}={shown(value)} is not allowed; use one of {allowed}")
        return value
    if origin in (typing.Union, types.UnionType):
        last: ConfigError | None = None
        for t in typing.get_args(typ):
            try:
                return _coerce(value, t, where, text=text)
            except ConfigError as err:
                last = err
        raise last or ConfigError(f"{where}={shown(value)} is not allowed")
    from_text = text and isinstance(value, str)
    if typ is bool:
        if isinstance(value, bool):
            return value
        if from_text and value.strip().lower() in _TRUE + _FALSE:
            return value.strip().lower() in _TRUE
        raise ConfigError(f"{where}={shown(value)} is not allowed; use true or false")
    if typ is int:
        if from_text and _INT_TEXT.fullmatch(value.strip()):
            return int(value.strip())
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            return int(value)
        got = "" if from_text else f", not {_type_name(value)}"
        raise ConfigError(f"{where}={shown(value)} is not allowed; use an integer{got}")
    if typ is float:
        if from_text and value.isascii():
            try:
                return float(value.strip())
            except ValueError:
                pass
        elif isinstance(value, numbers.Real) and not isinstance(value, bool):
            return float(value)
        got = "" if from_text else f", not {_type_name(value)}"
        raise ConfigError(f"{where}={shown(value)} is not allowed; use a number{got}")
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}={shown(value)} is not allowed; use a string")
        return value
    raise AssertionError(f"no conversion to {shown(typ)} for {where}")  # a new field type: a bug


def _layer(base: ExperimentConfig, data: dict[str, Any], *, text: bool) -> dict[str, Any]:
    """Dotted-key values (``episodes``, ``sarsa.alpha``) converted to fields: top-level values
    as their type, nested ones as dicts of converted values (merged into ``base``'s later)."""
    grouped: dict[str, Any] = {}
    for key, value in data.items():
        if not isinstance(key, str):
            raise ConfigError(f"field names must be strings, got {shown(key)}")
        head, _, rest = key.partition(".")
        if rest:
            value = {rest: value}
        if head not in grouped:
            grouped[head] = dict(value) if isinstance(value, dict) else value
            continue
        prev = grouped[head]
        twice = (
            set(prev) & set(value) if isinstance(prev, dict) and isinstance(value, dict) else {""}
        )
        if twice:
            sub = sorted(f"{head}.{k}" if k else head for k in twice)
            raise ConfigError(
                f"{', '.join(sub)} is set twice (as a whole and by field?); set it once"
            )
        prev.update(value)
    hints = typing.get_type_hints(ExperimentConfig)
    out: dict[str, Any] = {}
    for key, value in grouped.items():
        if key not in hints:
            known = sorted(f.name for f in fields(ExperimentConfig))
            hint = " (name the preset with --preset, or in a file)" if key == "preset" else ""
            raise ConfigError(f"unknown field {shown(key)}{hint}; known: {known}")
        current = getattr(base, key)
        if typing.get_origin(hints[key]) is dict:  # a value that is itself a mapping
            out[key] = _coerce(value, hints[key], key, text=text)
        elif dataclasses.is_dataclass(current):
            if isinstance(value, dict):
                sub_hints = typing.get_type_hints(type(current))
                known_sub = sorted(f.name for f in fields(current))
                for k in value:
                    if not isinstance(k, str) or k not in sub_hints:
                        raise ConfigError(f"unknown field(s) ['{key}.{k}']; known: {known_sub}")
                out[key] = {
                    k: _coerce(v, sub_hints[k], f"{key}.{k}", text=text) for k, v in value.items()
                }
                continue
            out[key] = _coerce(value, hints[key], key, text=text)
        elif isinstance(value, dict):
            raise ConfigError(f"{key} is not a table of fields: set it as {key} = VALUE")
        else:
            out[key] = _coerce(value, hints[key], key, text=text)
    return out


def _apply(base: ExperimentConfig, layers: list[dict[str, Any]]) -> ExperimentConfig:
    """``base`` with every layer's converted fields, later layers winning, built (and so
    validated) once: a combination is checked whole, never one layer at a time."""
    merged: dict[str, Any] = {}
    for layer in layers:
        for key, value in layer.items():
            if dataclasses.is_dataclass(getattr(base, key)) and isinstance(value, dict):
                # None, an earlier layer's dict or a dataclass instance (a layer's own value)
                prev: Any = merged.get(key)
                if dataclasses.is_dataclass(prev) and not isinstance(prev, type):
                    prev = asdict(prev)
                merged[key] = {**(prev or asdict(getattr(base, key))), **value}
            else:
                merged[key] = value
    for key, value in merged.items():
        if dataclasses.is_dataclass(getattr(base, key)) and isinstance(value, dict):
            merged[key] = type(getattr(base, key))(**value)
    return replace(base, **merged) if merged else base


def with_overrides(base: ExperimentConfig, overrides: dict[str, Any]) -> ExperimentConfig:
    """``base`` with dotted-key overrides (``episodes=100``, ``sarsa.alpha=0.1``) applied;
    string values are parsed as command-line text (see the module docstring)."""
    if not isinstance(overrides, dict):
        raise ConfigError(f"overrides must be a mapping of FIELD to VALUE, got {shown(overrides)}")
    return _apply(base, [_layer(base, overrides, text=True)])


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise ConfigError(f"the key {k!r} is set twice")
        out[k] = v
    return out


def config_from_json(text: str, *, source: str | Path | None = None) -> ExperimentConfig:
    """The inverse of :meth:`ExperimentConfig.to_json`, validated like any other input.

    A bad document raises :class:`StoreError` naming ``source`` (the store or file it came
    from) when given, else :class:`ConfigError`; both say what is wrong."""

    def fail(problem: str) -> Exception:
        if source is not None:
            return StoreError(
                source,
                f"its stored experiment config is damaged ({problem}); rerun into an empty --out",
            )
        return ConfigError(f"the experiment config JSON is not valid: {problem}")

    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise fail("not UTF-8 text") from None
    if not isinstance(text, str):
        raise fail(f"a {type(text).__name__}, not JSON text")
    try:
        data = json.loads(text, object_pairs_hook=_no_duplicates)
    except json.JSONDecodeError as err:
        raise fail(f"not JSON: {err.msg} at line {err.lineno} column {err.colno}") from None
    except ConfigError as err:
        raise fail(str(err)) from None
    except RecursionError:
        raise fail("nested too deeply") from None
    if not isinstance(data, dict):
        raise fail(f"the top level is {_type_name(data)}, not an object of fields")
    # A stored config is read with the defaults it was written under: a learner's settings it
    # does not hold (a store older than the setting) take their historic defaults, not today's.
    for k in AGENT_SECTIONS:
        held = data.get(k)
        if held is None or isinstance(held, dict):
            data[k] = {**DEFAULTS_UNHASHED[k], **(held or {})}
    data.setdefault("baselines_release", 1)  # stored before the baselines had releases
    try:
        return _apply(ExperimentConfig(), [_layer(ExperimentConfig(), data, text=False)])
    except ConfigError as err:
        raise fail(str(err)) from None


def parse_assignments(items: list[str]) -> dict[str, str]:
    """``["episodes=100", "sarsa.alpha=0.1"]`` -> a dict; a malformed item, or a field given
    twice, is an error."""
    if not isinstance(items, (list, tuple)):
        raise ConfigError(f"overrides must be a list of FIELD=VALUE items, got {shown(items)}")
    out: dict[str, str] = {}
    for item in items:
        if not isinstance(item, str):
            raise ConfigError(f"override {item!r} is not FIELD=VALUE text")
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"override {item!r} is not FIELD=VALUE (e.g. episodes=100)")
        if key in out:
            raise ConfigError(
                f"override {item!r}: {key} is already set to {out[key]!r}; set each field once"
            )
        out[key] = value.strip()
    return out


# ---------------------------------------------------------------------- files
CONFIG_SUFFIXES = (".toml", ".yaml", ".yml")


def load_config_file(path: str | Path) -> dict[str, Any]:
    """A TOML or YAML experiment file as a dict (``preset = "quick"`` may name the base)."""
    if not isinstance(path, (str, Path)) or not str(path).strip():
        raise ConfigError(f"config file {path!r} is not allowed; use a .toml or .yaml file path")
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in CONFIG_SUFFIXES:
        raise ConfigError(f"config file {str(path)!r}: use a .toml, .yaml or .yml file")
    if path.is_dir():
        raise ConfigError(f"config file {str(path)!r} is a directory, not a file")
    if not path.is_file():
        raise ConfigError(f"config file {str(path)!r} does not exist")
    try:
        raw = read_bounded(path)
    except OSError as err:
        raise ConfigError(
            f"{path}: the config file cannot be read ({err.strerror or err})"
        ) from None
    if b"\x00" in raw:
        raise ConfigError(f"{path}: not a UTF-8 text file (it holds NUL bytes: a binary file?)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"{path}: not a UTF-8 text file (byte {err.start} is {raw[err.start]:#04x})"
        ) from None
    text = text.removeprefix("\ufeff")  # a byte-order mark some editors write
    if suffix == ".toml":
        try:
            import tomllib
        except ImportError:  # Python 3.10
            import tomli as tomllib

        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            twice = "a key set twice? " if "overwrite" in str(err) else ""
            raise ConfigError(f"{path}: not valid TOML ({twice}{err})") from None
        except RecursionError:
            raise ConfigError(f"{path}: not valid TOML (nested too deeply)") from None
    else:
        try:
            import yaml
        except ImportError:
            raise ConfigError("YAML config files need PyYAML: pip install pyyaml") from None
        try:
            data = load_yaml_strict(text)
        except yaml.YAMLError as err:
            raise ConfigError(yaml_error(path, err)) from None
        except RecursionError:
            raise ConfigError(f"{path}: not valid YAML (nested too deeply)") from None
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(
                f"{path}: the top level must be a mapping of fields, not {_type_name(data)}"
            )
    if not data:
        raise ConfigError(
            f'{path}: the file sets nothing; give a preset (preset = "quick") or fields'
        )
    return data


def resolve(
    *,
    preset_name: str | None = None,
    file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> ExperimentConfig:
    """Preset, then file, then command-line overrides, each on top of the previous; the
    result is validated once, as a whole. ``preset_name`` (``--preset``) wins over the file's
    ``preset``, as the command line wins over the file everywhere."""
    data = load_config_file(file) if file is not None else {}
    file_preset = data.pop("preset", None)
    if preset_name is None and file_preset is not None:
        try:
            base = preset(file_preset)
        except ConfigError as err:
            raise ConfigError(f"{file}: {err}") from None
    else:
        base = preset(preset_name or "quick")
    layers, blame = [], None
    if data:
        try:
            layers.append(_layer(base, data, text=False))
        except ConfigError as err:
            raise ConfigError(f"{file}: {err}") from None
        blame = file
    if overrides:
        layers.append(_layer(base, overrides, text=True))
        blame = None  # a value of either may be the bad one: the message names it
    try:
        return _apply(base, layers)
    except ConfigError as err:
        if blame is None:
            raise
        raise ConfigError(f"{blame}: {err}") from None
