"""Experiments as typed configs: presets, TOML/YAML files and ``field=value`` overrides.

Every value is validated here, before anything runs; a bad one raises ValueError naming the
field and what is allowed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import types
import typing
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from ..agents.options import OptionConfig
from ..agents.sarsa import SarsaConfig
from ..agents.soda import CONDITIONS
from ..envs.config import MAX_EPISODE_STEPS
from ..envs.layouts import load_layout
from .sb3 import SB3_AGENTS, hyperparams, sb3_env_id

BACKENDS = ("local", "ray")
GNG_CONFIGS = ("literal", "calibrated")


@dataclass(frozen=True)
class ExperimentConfig:
    """The paper's experiment (spec §6) and its smaller siblings.

    Runs are (condition, GNG seed, run index); each GNG is trained on its own seeded random
    walk of ``gng_steps`` steps and shared by the ``runs_per_gng`` runs of both conditions.
    """

    name: str = "custom"
    layout: str = "tmaze"
    gng_config: str = "calibrated"
    n_gngs: int = 10
    gng_steps: int = 500_000
    runs_per_gng: int = 12
    episodes: int = 5000
    conditions: tuple[str, ...] = CONDITIONS
    max_episode_steps: int = MAX_EPISODE_STEPS
    seed: int = 0  # GNG g has seed seed + g; run r of GNG g has seed 1000 * (seed + g) + r
    sarsa: SarsaConfig = field(default_factory=SarsaConfig)
    options: OptionConfig = field(default_factory=OptionConfig)
    checkpoint_every: int = 25  # episodes between checkpoints of an agent run
    workers: int = 0  # 0: one per CPU core
    backend: str = "local"
    video_frames: int = 400  # frames of the learned-A1 video (0: no video)
    # Primitive steps per run (0: no step budget). Required for stable-baselines3 agents; a
    # SODA run then also stops at the first episode end past it, so budgets are equal.
    budget_steps: int = 0

    def __post_init__(self) -> None:
        def positive_int(name: str) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}={v!r} is not allowed; use an integer >= 1")

        for name in ("n_gngs", "gng_steps", "runs_per_gng", "episodes", "max_episode_steps"):
            positive_int(name)
        positive_int("checkpoint_every")
        v = self.video_frames
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ValueError(f"video_frames={v!r} is not allowed; use an integer >= 0 (0: none)")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 0:
            raise ValueError(f"workers={self.workers!r} is not allowed; use 0 (all cores) or more")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed={self.seed!r} is not allowed; use an integer >= 0")
        if self.gng_config not in GNG_CONFIGS:
            raise ValueError(
                f"gng_config={self.gng_config!r} is not allowed; use one of {GNG_CONFIGS}"
            )
        if self.backend not in BACKENDS:
            raise ValueError(f"backend={self.backend!r} is not allowed; use one of {BACKENDS}")
        conds = tuple(self.conditions)
        allowed = CONDITIONS + tuple(SB3_AGENTS)
        if not conds or any(c not in allowed for c in conds) or len(set(conds)) != len(conds):
            raise ValueError(
                f"conditions={self.conditions!r} is not allowed; use distinct values of {allowed}"
            )
        b = self.budget_steps
        if isinstance(b, bool) or not isinstance(b, int) or b < 0:
            raise ValueError(f"budget_steps={b!r} is not allowed; use an integer >= 0")
        if b == 0 and any(c in SB3_AGENTS for c in conds):
            raise ValueError(
                "stable-baselines3 agents need a primitive-step budget: set budget_steps "
                "(e.g. --set budget_steps=2000000); SODA runs then get the same budget"
            )
        for agent in (c for c in conds if c in SB3_AGENTS):
            hyperparams(agent, sb3_env_id(self.layout))  # a missing entry fails here, not later
        object.__setattr__(self, "conditions", conds)
        try:
            load_layout(self.layout)
        except ValueError as err:
            raise ValueError(f"layout={self.layout!r} is not allowed: {err}") from None

    # ------------------------------------------------------------------ derived
    def gng_seeds(self) -> list[int]:
        return [self.seed + g for g in range(self.n_gngs)]

    def run_seed(self, gng_seed: int, run: int) -> int:
        return 1000 * gng_seed + run

    def config_hash(self) -> str:
        """Hash of everything that changes results: not the name, workers, backend, video or
        checkpoint interval; the layout by its content, not its name or path."""
        data = asdict(self)
        for k in ("name", "workers", "backend", "video_frames", "checkpoint_every"):
            data.pop(k)
        data["layout"] = load_layout(self.layout).to_text()
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    def total_runs(self) -> int:
        return self.n_gngs * self.runs_per_gng * len(self.conditions)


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
}


def preset(name: str) -> ExperimentConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; use one of {sorted(PRESETS)}")
    return PRESETS[name]


# ---------------------------------------------------------------------- overrides and files
def _coerce(value: Any, typ: Any, where: str) -> Any:
    """``value`` (from a file or the command line) as the field's type."""
    origin = typing.get_origin(typ)
    if dataclasses.is_dataclass(typ):
        if isinstance(value, typ):
            return value
        if not isinstance(value, dict):
            raise ValueError(f"{where} must be a table of fields, got {value!r}")
        return _build(typ, value, where)
    if origin is tuple:
        if isinstance(value, str):
            value = [v.strip() for v in value.split(",") if v.strip()]
        if not isinstance(value, (list, tuple)):
            raise ValueError(f"{where} must be a list, got {value!r}")
        (item,) = {a for a in typing.get_args(typ) if a is not Ellipsis}
        return tuple(_coerce(v, item, where) for v in value)
    if origin in (typing.Union, types.UnionType):
        last: ValueError | None = None
        for t in typing.get_args(typ):
            try:
                return _coerce(value, t, where)
            except ValueError as err:
                last = err
        raise last or ValueError(f"{where}: bad value {value!r}")
    if typ is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "1", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("false", "0", "no", "off"):
            return False
        raise ValueError(f"{where}={value!r} is not allowed; use true or false")
    if typ is int:
        if isinstance(value, bool):
            raise ValueError(f"{where}={value!r} is not allowed; use an integer")
        if isinstance(value, int):
            return value
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{where}={value!r} is not allowed; use an integer") from None
        if not math.isfinite(f) or f != int(f):
            raise ValueError(f"{where}={value!r} is not allowed; use an integer")
        return int(f)
    if typ is float:
        try:
            return float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{where}={value!r} is not allowed; use a number") from None
    if typ is str:
        if not isinstance(value, str):
            raise ValueError(f"{where}={value!r} is not allowed; use a string")
        return value
    return value


def _build(cls: type, data: dict[str, Any], prefix: str = "") -> Any:
    hints = typing.get_type_hints(cls)
    known = {f.name for f in fields(cls) if f.init}
    unknown = sorted(set(data) - known)
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ValueError(f"unknown field(s) {[where + u for u in unknown]}; known: {sorted(known)}")
    kwargs = {
        k: _coerce(v, hints[k], f"{prefix + '.' if prefix else ''}{k}") for k, v in data.items()
    }
    return cls(**kwargs)


def with_overrides(base: ExperimentConfig, overrides: dict[str, Any]) -> ExperimentConfig:
    """``base`` with dotted-key overrides (``episodes=100``, ``sarsa.alpha=0.1``) applied."""
    data: dict[str, Any] = {}
    for key, value in overrides.items():
        head, _, rest = key.partition(".")
        if rest:
            data.setdefault(head, {})
            if not isinstance(data[head], dict):
                raise ValueError(f"{head} is set both as a whole and by field")
            data[head][rest] = value
        else:
            data[head] = value
    hints = typing.get_type_hints(ExperimentConfig)
    merged: dict[str, Any] = {}
    for key, value in data.items():
        if key not in hints:
            known = sorted(f.name for f in fields(ExperimentConfig))
            raise ValueError(f"unknown field {key!r}; known: {known}")
        current = getattr(base, key)
        if isinstance(value, dict) and dataclasses.is_dataclass(current):
            merged[key] = _build(type(current), {**asdict(current), **value}, key)
        else:
            merged[key] = _coerce(value, hints[key], key)
    return replace(base, **merged)


def config_from_json(text: str) -> ExperimentConfig:
    """The inverse of :meth:`ExperimentConfig.to_json` (validated like any other input)."""
    return with_overrides(ExperimentConfig(), json.loads(text))


def parse_assignments(items: list[str]) -> dict[str, str]:
    """``["episodes=100", "sarsa.alpha=0.1"]`` -> a dict; a malformed item is an error."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"override {item!r} is not FIELD=VALUE (e.g. episodes=100)")
        out[key.strip()] = value.strip()
    return out


def load_config_file(path: str | Path) -> dict[str, Any]:
    """A TOML or YAML experiment file as a dict (``preset = "quick"`` may name the base)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"config file {str(path)!r} does not exist")
    text = path.read_text()
    if path.suffix == ".toml":
        try:
            import tomllib
        except ImportError:  # Python 3.10
            import tomli as tomllib

        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ValueError(f"{path}: not valid TOML: {err}") from None
    if path.suffix in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError:
            raise ValueError("YAML config files need PyYAML: pip install pyyaml") from None
        try:
            data = yaml.safe_load(text) or {}
        except yaml.YAMLError as err:
            raise ValueError(f"{path}: not valid YAML: {err}") from None
        if not isinstance(data, dict):
            raise ValueError(f"{path}: the top level must be a mapping of fields")
        return data
    raise ValueError(f"config file {str(path)!r}: use a .toml, .yaml or .yml file")


def resolve(
    *,
    preset_name: str | None = None,
    file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> ExperimentConfig:
    """Preset, then file, then command-line overrides, each on top of the previous."""
    data = load_config_file(file) if file is not None else {}
    file_preset = data.pop("preset", None)
    name = preset_name or file_preset or "quick"
    base = preset(name)
    flat: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, dict):
            flat.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            flat[k] = v
    cfg = with_overrides(base, flat) if flat else base
    return with_overrides(cfg, overrides or {}) if overrides else cfg
