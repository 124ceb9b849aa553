"""The shipped stable-baselines3 baselines and their hyperparameters: which agents there are,
on which env, and the rl-zoo-style files (``baselines/*.yml``) that hold their settings.
Training them is :mod:`.sb3`'s; this module only names and reads them, so that configs and
the agent registry can check an SB3 agent without importing SB3."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from ...agents.checks import check_int
from ...errors import ConfigError, StoreError
from ...yaml_strict import load_yaml_strict, read_bounded, yaml_error

MAX_ENVS = 1024  # n_envs of a hyperparameter entry: environments stepped side by side
# SB3 and plugin agents' run seeds: SB3 seeds numpy's legacy global generator, which takes 32 bits
MAX_SB3_SEED = 2**32 - 1

# Keys an rl-zoo file has that are the zoo's, not the algorithm's: the zoo's `train` reads
# `n_timesteps` as its training length; soda-bench runs train for the experiment's
# `budget_steps`, the same for every agent, so it is checked and dropped (and changes no hash).
ZOO_ONLY_KEYS = ("n_timesteps",)
# Hyperparameters that may be a schedule, written as the zoo writes one: "lin_3e-4" decays
# linearly from 3e-4 to 0 over the run (rl_zoo3.exp_manager._preprocess_schedules).
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")

# agent name -> (SB3 class, action space of the env it learns on)
SB3_AGENTS: dict[str, tuple[str, str]] = {
    "dqn": ("DQN", "discrete"),
    "ppo": ("PPO", "discrete"),
    "a2c": ("A2C", "discrete"),
    "ppo-cont": ("PPO", "continuous"),
    "sac-cont": ("SAC", "continuous"),
    "dqn-options": ("DQN", "options"),
    "ppo-options": ("PPO", "options"),
}


def baselines_dir() -> Path:
    """``baselines/`` beside the package in a checkout, inside it in a wheel."""
    pkg = Path(__file__).resolve().parents[2]  # soda_bench/, from experiments/lineup/
    for p in (pkg / "baselines", pkg.parent / "baselines"):
        if p.is_dir():
            return p
    raise StoreError(
        pkg / "baselines",
        "the baselines/ hyperparameter files are missing from this install; reinstall soda_bench",
    )


def check_agent(agent: Any) -> str:
    """``agent`` if it names an SB3 agent, else a ConfigError listing them."""
    if not isinstance(agent, str) or agent not in SB3_AGENTS:
        raise ConfigError(f"unknown SB3 agent {agent!r}; available: {sorted(SB3_AGENTS)}")
    return agent


def sb3_env_id(layout: str) -> str:
    """The Gymnasium id of a layout: its own id if it is a shipped layout, else the T-maze's
    (whose id also keys the hyperparameter files)."""
    from ...envs.registration import ENV_IDS

    return ENV_IDS.get(layout, ENV_IDS["tmaze"])


# The baselines' releases. ``baselines/*.yml`` hold the newest; when a release changes a file,
# the file as the releases before it had it is kept in ``baselines/releases/N/`` (N the last
# release that had it), so that every experiment reads the entries its release shipped and a
# store or published directory made before keeps its hash (an experiment records its release:
# ExperimentConfig.baselines_release; a config stored before releases existed is release 1).
BASELINES_RELEASE = 2
RELEASES = {
    1: "the hand-tuned settings (docs/baselines.md, the tuning pass)",
    2: "PPO's T-maze entry from its Optuna study (published/optuna-ppo, trial 7)",
}


def check_release(release: Any) -> int:
    """``release`` if it is a release of the baselines, else a ConfigError listing them."""
    if isinstance(release, bool) or not isinstance(release, int) or release not in RELEASES:
        raise ConfigError(
            f"baselines_release={release!r} is not allowed; use one of {sorted(RELEASES)} "
            f"({BASELINES_RELEASE}, the newest, is the default)"
        )
    return release


def baseline_file(algo: str, release: int = BASELINES_RELEASE) -> Path:
    """The hyperparameter file of ``algo`` (``"ppo"``) as ``release`` shipped it."""
    base = baselines_dir()
    for r in range(check_release(release), BASELINES_RELEASE):
        frozen = base / "releases" / str(r) / f"{algo}.yml"
        if frozen.is_file():  # a later release changed it: this is the file before
            return frozen
    return base / f"{algo}.yml"


def hyperparams(agent: str, env_id: str, *, release: int = BASELINES_RELEASE) -> dict[str, Any]:
    """The ``baselines/`` entry of shipped agent ``agent`` on ``env_id`` as the baselines'
    ``release`` shipped it (see :func:`zoo_entry`)."""
    check_agent(agent)
    algo, space = SB3_AGENTS[agent]
    return zoo_entry(baseline_file(algo.lower(), release), env_id=env_id, space=space, agent=agent)


def zoo_entry(
    path: str | Path, *, env_id: str, space: str, agent: str, shipped: bool = True
) -> dict[str, Any]:
    """The entry of an rl-zoo-style hyperparameter file (env id -> hyperparameters; the
    continuous env under its own id, the options env under ``<env id>/options``) for
    ``agent`` on ``env_id``'s ``space`` env.

    The file is read like an experiment file (UTF-8, a key given twice refused) and the entry
    checked: a mapping of names to values, ``policy`` a string, ``n_envs`` a count. Names the
    agent does not take are refused when its run is configured. A file that cannot be read is
    a broken install if ``shipped`` (a StoreError), else the user's mistake (a ConfigError).
    """
    path = Path(path)
    try:
        text = read_bounded(path).decode("utf-8")
    except OSError as err:
        if shipped:
            raise StoreError(path, f"cannot be read ({err.strerror or err})") from None
        raise ConfigError(
            f"hyperparameter file {str(path)!r} cannot be read ({err.strerror or err})"
        ) from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a UTF-8 text file") from None
    try:
        table = load_yaml_strict(text) or {}
    except Exception as err:  # yaml.YAMLError, or RecursionError for absurd nesting
        raise ConfigError(yaml_error(path, err)) from None
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of env ids to entries")
    key = _entry_key(table, env_id, space)
    if key not in table:
        raise ConfigError(
            f"{path} has no entry {key!r} for agent {agent!r}; it has {sorted(map(str, table))}"
        )
    entry = table[key]
    if not isinstance(entry, dict) or not all(isinstance(k, str) for k in entry):
        raise ConfigError(f"{path}: entry {key!r} must be a mapping of hyperparameter names")
    if not isinstance(entry.get("policy", "MlpPolicy"), str):
        raise ConfigError(f"{path}: entry {key!r}: policy={entry['policy']!r}; use a name")
    if "n_envs" in entry:
        check_int("n_envs", entry["n_envs"], lo=1, hi=MAX_ENVS, what=f" ({path}, entry {key!r})")
    entry = dict(entry)
    n = entry.pop("n_timesteps", 1)
    if isinstance(n, bool) or not isinstance(n, (int, float)) or not n >= 1:
        raise ConfigError(
            f"{path}: entry {key!r}: n_timesteps={n!r}; use a number of steps >= 1 (the zoo's "
            "training length; soda-bench runs train for the experiment's budget_steps)"
        )
    check_schedules(entry, where=f"{path}: entry {key!r}")
    read_policy_kwargs(entry, where=f"{path}: entry {key!r}")
    read_normalize(entry, where=f"{path}: entry {key!r}")
    return entry


# The activations a policy_kwargs may name (``activation_fn``), as the zoo's files write them
# (``nn.ReLU``: the zoo evaluates the text with torch.nn imported as nn) or as its Optuna
# search names them ("relu"); looked up in this table, never evaluated. The canonical spelling
# is the zoo's, so that a file soda-bench writes trains with the zoo's own `train` too.
ACTIVATIONS = ("nn.Tanh", "nn.ReLU", "nn.ELU", "nn.LeakyReLU", "nn.SiLU", "nn.GELU")
_ACTIVATION_NAMES = {
    **{a: a for a in ACTIVATIONS},
    **{a[3:].lower(): a for a in ACTIVATIONS},
    "leaky_relu": "nn.LeakyReLU",
}
_SHORT_NAMES = sorted(set(_ACTIVATION_NAMES) - set(ACTIVATIONS))


def read_policy_kwargs(params: dict[str, Any], *, where: str) -> None:
    """``policy_kwargs`` in place as a mapping: the zoo's string form (``"dict(net_arch=[64,
    64], activation_fn=nn.ReLU)"``, which the zoo runs through ``eval``) is read without
    running it, literals and the activations of :data:`ACTIVATIONS` only; an
    ``activation_fn`` is kept as the zoo spells it (``"relu"`` reads as ``"nn.ReLU"``), which
    :func:`sb3_policy_kwargs` turns into torch's class. Anything else is refused naming the
    mapping form."""
    value = params.get("policy_kwargs")
    if value is None:
        return
    value = _text_literal(value)
    if not isinstance(value, dict):
        raise ConfigError(
            f"{where}: policy_kwargs={params['policy_kwargs']!r} is not allowed: give a "
            "mapping of literal values, e.g. policy_kwargs: {net_arch: [64, 64]} (or the "
            'zoo\'s "dict(net_arch=[64, 64])"); the only code it may name is an activation_fn '
            f"of {', '.join(ACTIVATIONS)}"
        )
    if "activation_fn" in value:
        act = value["activation_fn"]
        if isinstance(act, type) and act.__module__.startswith("torch.nn"):
            act = f"nn.{act.__name__}"  # torch's class itself, from Python: by its name
        if not isinstance(act, str) or act.strip() not in _ACTIVATION_NAMES:
            raise ConfigError(
                f"{where}: policy_kwargs activation_fn={act!r} is not allowed; use one of "
                f"{', '.join(ACTIVATIONS)} (or {', '.join(_SHORT_NAMES)})"
            )
        value = {**value, "activation_fn": _ACTIVATION_NAMES[act.strip()]}
    params["policy_kwargs"] = value


def sb3_policy_kwargs(policy_kwargs: dict[str, Any]) -> dict[str, Any]:
    """``policy_kwargs`` as SB3 takes them: a named ``activation_fn`` (:data:`ACTIVATIONS`)
    as torch's class (imports torch)."""
    name = policy_kwargs.get("activation_fn")
    if name is None:
        return policy_kwargs
    from torch import nn

    return {**policy_kwargs, "activation_fn": getattr(nn, name.removeprefix("nn."))}


def policy_kwargs_text(policy_kwargs: dict[str, Any]) -> str | dict[str, Any]:
    """``policy_kwargs`` as a ``baselines/*.yml`` file holds them: a mapping, or, with an
    ``activation_fn``, the zoo's string form (``"dict(activation_fn=nn.ReLU, net_arch=...)"``),
    which the zoo's ``train`` evaluates and :func:`read_policy_kwargs` reads back."""
    if "activation_fn" not in policy_kwargs:
        return policy_kwargs

    def text(v: Any) -> str:
        if isinstance(v, dict):
            return "dict(" + ", ".join(f"{k}={text(x)}" for k, x in v.items()) + ")"
        if isinstance(v, list):
            return "[" + ", ".join(text(x) for x in v) + "]"
        return repr(v)

    return (
        "dict("
        + ", ".join(
            f"{k}={v if k == 'activation_fn' else text(v)}" for k, v in policy_kwargs.items()
        )
        + ")"
    )


def _text_literal(value: Any) -> Any:
    """A value the zoo may write as Python text (``"dict(net_arch=[64])"``), as the literal
    it spells (:func:`_literal`, never evaluated); any other value, or text that is no such
    literal, as it is."""
    if not isinstance(value, str):
        return value
    import ast

    try:
        return _literal(ast.parse(value.strip(), mode="eval").body)
    except (SyntaxError, ValueError, RecursionError):
        return value


def _literal(node: Any) -> Any:
    """A literal Python expression's value: numbers, strings, booleans, None, lists, tuples
    (as lists) and mappings, written ``{...}`` or ``dict(key=...)``; ValueError otherwise."""
    import ast

    if isinstance(node, ast.Constant) and isinstance(
        node.value, (int, float, str, bool, type(None))
    ):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        inner = _literal(node.operand)
        if isinstance(inner, (int, float)) and not isinstance(inner, bool):
            return -inner
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_literal(v) for v in node.elts]
    if isinstance(node, ast.Dict):
        keys = [k.value if isinstance(k, ast.Constant) else None for k in node.keys]
        if all(isinstance(k, str) for k in keys):
            return {k: _literal(v) for k, v in zip(keys, node.values, strict=True)}
    if (  # nn.ReLU: an activation the table names, as its name (never looked up as code)
        isinstance(node, ast.Attribute)
        and isinstance(node.value, ast.Name)
        and f"{node.value.id}.{node.attr}" in ACTIVATIONS
    ):
        return f"{node.value.id}.{node.attr}"
    if (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Name)
        and node.func.id == "dict"
        and not node.args
        and all(kw.arg is not None for kw in node.keywords)
    ):
        return {kw.arg: _literal(kw.value) for kw in node.keywords}
    raise ValueError("not a literal")


def _entry_key(table: dict[str, Any], env_id: str, space: str) -> str:
    """The key of a file's entry for ``env_id``'s ``space`` env: the id itself (discrete), the
    continuous env's own id (``soda_bench/TMazeContinuous-v0``; ``<id>/continuous`` as
    well), ``<id>/options`` for the options SMDP (no Gymnasium id: it needs a GNG)."""
    if space == "discrete":
        return env_id
    if space == "continuous":
        from ...envs.registration import CONTINUOUS_IDS, ENV_IDS

        own = {ENV_IDS[k]: v for k, v in CONTINUOUS_IDS.items()}.get(env_id)
        if own is not None and (own in table or f"{env_id}/{space}" not in table):
            return own
    return f"{env_id}/{space}"


_LINEAR = re.compile(r"lin_([0-9.eE+-]+)")


def check_schedules(params: dict[str, Any], *, where: str) -> None:
    """Refuse a schedule hyperparameter given as a string other than the zoo's ``lin_X``."""
    for key in SCHEDULE_KEYS:
        value = params.get(key)
        if not isinstance(value, str):
            continue
        m = _LINEAR.fullmatch(value.strip())
        try:
            ok = m is not None and float(m.group(1)) > 0
        except ValueError:
            ok = False
        if not ok:
            raise ConfigError(
                f"{where}: {key}={value!r} is not allowed; use a number, or lin_X for a linear "
                "decay from X to 0 over the run (e.g. lin_3e-4)"
            )


class LinearSchedule:
    """``initial`` times the share of the run left: the zoo's ``lin_X`` (SB3 calls a schedule
    with progress_remaining, 1 at the start and 0 at the end)."""

    def __init__(self, initial: float) -> None:
        self.initial = float(initial)

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial

    def __repr__(self) -> str:
        return f"lin_{self.initial:g}"


def with_schedules(params: dict[str, Any]) -> dict[str, Any]:
    """``params`` with each ``lin_X`` string (checked by :func:`check_schedules`) as a
    :class:`LinearSchedule`."""
    out = dict(params)
    for key in SCHEDULE_KEYS:
        if isinstance(out.get(key), str):
            out[key] = LinearSchedule(float(out[key].strip()[4:]))
    return out


def sb3_parameters(model_class: Any) -> set[str]:
    """The hyperparameter names an SB3 algorithm class takes (the runner sets the env, seed,
    device and verbosity), and the zoo's ``normalize`` (:func:`read_normalize`)."""
    import inspect

    taken = set(inspect.signature(model_class.__init__).parameters)
    return (taken - {"self", "env", "seed", "device", "verbose"}) | {"normalize"}


# The zoo's `normalize` (rl_zoo3.exp_manager): true wraps the env in SB3's VecNormalize, which
# scales observations and rewards by their running statistics (the episodes' returns stay the
# env's); a mapping (or the zoo's string of one) sets these of VecNormalize's keywords.
NORMALIZE_KEYWORDS = {"norm_obs": bool, "norm_reward": bool, "clip_obs": float,
                      "clip_reward": float, "epsilon": float}  # fmt: skip


def read_normalize(params: dict[str, Any], *, where: str) -> None:
    """``normalize`` in place as False, True or a mapping of :data:`NORMALIZE_KEYWORDS`
    (the zoo's string form, ``"{'norm_obs': True, 'norm_reward': False}"``, read without
    running it); anything else is refused naming what is allowed."""
    if "normalize" not in params:
        return
    value = _text_literal(params["normalize"])
    ok = isinstance(value, bool) or (
        isinstance(value, dict)
        and all(
            k in NORMALIZE_KEYWORDS
            and (
                isinstance(v, bool)
                if NORMALIZE_KEYWORDS[k] is bool
                else isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0
            )
            for k, v in value.items()
        )
    )
    if not ok:
        raise ConfigError(
            f"{where}: normalize={params['normalize']!r} is not allowed; use true, false or a "
            f"mapping of VecNormalize's {', '.join(NORMALIZE_KEYWORDS)} (booleans for norm_*, "
            "numbers > 0 for the rest), e.g. normalize: {norm_obs: true, norm_reward: false}"
        )
    params["normalize"] = value


_ANNOTATED = {
    "int": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "float": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    "bool": lambda v: isinstance(v, bool),
    "str": lambda v: isinstance(v, str),
    "None": lambda v: v is None,
}


def _accepts(annotation: str, value: Any) -> bool | None:
    """Whether ``value`` fits an SB3 constructor's annotation (``"int | tuple[int, str]"``,
    as SB3 writes them); None where the annotation names a type this cannot judge."""
    verdict = False
    for token in (t.strip() for t in annotation.split("|")):
        if token in _ANNOTATED:
            check = _ANNOTATED[token]
        elif token.startswith(("dict[", "dict")):
            check = lambda v: isinstance(v, dict)  # noqa: E731
        elif token.startswith(("tuple[", "list[")):
            check = lambda v: isinstance(v, (list, tuple))  # noqa: E731
        elif token.startswith("collections.abc.Callable"):
            check = lambda v: isinstance(v, str) or callable(v)  # noqa: E731  (lin_X)
        else:
            return None
        verdict = verdict or check(value)
    return verdict


def check_values(agent: str, params: dict[str, Any], model_class: Any) -> None:
    """Refuse a hyperparameter whose value is not of the type ``model_class`` declares for
    it (``n_epochs: four``): SB3 itself would fail only once training reaches it."""
    import inspect

    try:
        parameters = inspect.signature(model_class.__init__).parameters
    except (TypeError, ValueError):
        return
    for name, value in params.items():
        p = parameters.get(name)
        annotation = getattr(p, "annotation", inspect.Parameter.empty)
        if annotation is inspect.Parameter.empty:
            continue
        if not isinstance(annotation, str):  # a type, or a union of them: as SB3 writes it
            annotation = annotation.__name__ if isinstance(annotation, type) else str(annotation)
        if _accepts(annotation, value) is False:
            raise ConfigError(
                f"agent {agent!r}: {name}={value!r} is not allowed; "
                f"{model_class.__name__} takes {annotation} for it"
            )


def check_hyperparams(agent: str, params: dict[str, Any], model_class: Any) -> None:
    """Refuse hyperparameter names ``model_class`` (the SB3 algorithm) does not take: SB3
    would raise a bare TypeError from deep inside its constructor."""
    taken = sb3_parameters(model_class)
    unknown = sorted(set(params) - taken)
    if unknown:
        algo, _ = SB3_AGENTS[agent]
        raise ConfigError(
            f"{baselines_dir() / (algo.lower() + '.yml')}: unknown {algo} hyperparameter(s) "
            f"{unknown} for agent {agent!r}; {algo} takes {sorted(taken)}"
        )
