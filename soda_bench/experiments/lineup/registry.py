"""Agents by name: SODA's learners, the shipped stable-baselines3 baselines, and anyone's.

``--agents`` and an experiment's ``conditions`` hold names; :func:`resolve` turns each into an
:class:`AgentEntry`. A name is one of

* ``A1`` / ``A0`` (also ``soda-a1``, ``soda-a0``): SODA's SMDP Sarsa(λ) learners, and the
  paper's future work as learners, ``A2`` (learned hill-climbing) and ``A1A0`` (A0
  bootstrapped from A1);
* a shipped baseline (``dqn``, ``ppo``, ..., see :data:`~.zoo.SB3_AGENTS`), hyperparameters
  from ``baselines/<algo>.yml``;
* ``MODULE:ATTR`` (``sb3_contrib:QRDQN``, ``mypkg.algos:MyPPO``) or ``FILE.py:ATTR``: an
  object imported from there;
* the name of an installed ``soda_bench.agents`` entry point.

An imported object is a stable-baselines3 agent if it is a subclass of SB3's
``BaseAlgorithm``, and otherwise must be an **agent factory** (the plugin protocol of
``docs/plugins.md``)::

    make(env, *, seed, budget_steps, gng, **hyperparameters) -> learner
    learner.learn(callback)  # step env; return once callback() returns False

An imported name may end in ``@discrete`` (the default), ``@continuous`` or ``@options`` to
choose the env it learns on (see :func:`~.spaces.make_env`). Hyperparameters of imported
agents come from the experiment's ``hyperparams`` (``--hyperparams FILE``), else the class's or
factory's defaults. Agents other than SODA's run as one batch: a plugin trains from its seed
and its episodes are stored when it ends, so it resumes at run granularity; an SB3 run
commits its episodes and a checkpoint of its whole model as it trains (:mod:`.sb3`), and
resumes from its last one.

A run's agent is resolved once, by :func:`bind`, into one complete entry: its kind, the space
of the env it learns on, its hyperparameters for the run's maze (checked, schedules built),
its env factory; :func:`.trainers.trainer_for` names the function that trains it. The runner hands
that entry down; nothing below it looks the name up again.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import hashlib
import importlib
import importlib.metadata
import importlib.util
import inspect
import sys
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ...agents.checks import shown
from ...agents.soda import LEARNERS
from ...errors import ConfigError
from .spaces import SPACES, make_env
from .zoo import (
    BASELINES_RELEASE,
    SB3_AGENTS,
    check_schedules,
    check_values,
    hyperparams,
    read_normalize,
    read_policy_kwargs,
    sb3_env_id,
    sb3_parameters,
    with_schedules,
)
from .zoo import check_hyperparams as check_shipped

ENTRY_POINT_GROUP = "soda_bench.agents"
SODA_ALIASES = {
    "soda-a0": "A0",
    "soda-a1": "A1",
    "soda-a2": "A2",
    "soda-a1a0": "A1A0",
    "a0": "A0",
    "a1": "A1",
    "a2": "A2",
    "a1a0": "A1A0",
}
# What a factory must accept besides the env: the runner passes these to every plugin.
FACTORY_KEYWORDS = ("seed", "budget_steps", "gng")
PLUGIN_DOCS = "docs/plugins.md"


@dataclass(frozen=True)
class AgentEntry:
    """What a name stands for.

    ``kind`` is ``"soda"``, ``"sb3"`` (a shipped baseline or an imported SB3 class),
    ``"plugin"`` (an agent factory) or, read with :func:`names_only`, ``"unloaded"`` (an
    imported name not imported); ``space`` the env it learns on; ``target`` the SB3 class or
    the factory (None for SODA and unloaded names; for a shipped baseline, its SB3 class once
    bound).

    :func:`bind` completes an entry for a run: ``hyperparameters`` (None until then) are the
    keyword arguments its class or factory gets, checked, with ``lin_X`` schedules built (an
    SB3 entry's ``policy`` and ``n_envs`` among them, which :mod:`.sb3` takes out), and
    ``make_env`` builds the env of its space (:func:`.spaces.make_env`; None for SODA,
    whose runs the runner plays on its own env).
    """

    name: str
    kind: str
    space: str
    target: Any = None
    imported: bool = False  # by import path or entry point: its hyperparameters are the config's
    hyperparameters: Mapping[str, Any] | None = field(default=None, compare=False)
    make_env: Callable[..., Any] | None = field(default=None, compare=False, repr=False)

    @property
    def bound(self) -> bool:
        """Completed for a run by :func:`bind`."""
        return self.hyperparameters is not None

    @property
    def one_batch(self) -> bool:
        """Trained start to end in one batch, not batch by batch as SODA's learners: a plugin
        resumes at run granularity, an SB3 run from the checkpoints it sends as it trains."""
        return self.kind != "soda"


_LOAD = contextvars.ContextVar("soda_bench_load_agents", default=True)


@contextlib.contextmanager
def names_only() -> Iterator[None]:
    """Within it, :func:`resolve` checks imported names by their form and imports nothing:
    reading a results store (report, compare, check) must not need the plugins that made it,
    which may live on another machine."""
    token = _LOAD.set(False)
    try:
        yield
    finally:
        _LOAD.reset(token)


def canonical(name: Any) -> Any:
    """The stored spelling of an agent name: ``soda-a1`` -> ``A1``, shipped names in lower
    case, imported names as given. Anything else is returned unchanged, for the check."""
    if not isinstance(name, str):
        return name
    name = name.strip()
    low = name.lower()
    if low in SODA_ALIASES:
        return SODA_ALIASES[low]
    if low in SB3_AGENTS:
        return low
    return name


def known_names() -> str:
    """The names an error lists: the built-in ones and the installed entry points."""
    eps = sorted(ep.name for ep in _entry_points())
    installed = (
        f"installed {ENTRY_POINT_GROUP} entry points: {', '.join(eps)}"
        if eps
        else (f"no {ENTRY_POINT_GROUP} entry points installed")
    )
    return (
        f"A0, A1, A2, A1A0 (or soda-a0, soda-a1, soda-a2, soda-a1a0), {', '.join(SB3_AGENTS)}, "
        "MODULE:ATTR or FILE.py:ATTR "
        f"(an SB3 algorithm class or an agent factory, see {PLUGIN_DOCS}); {installed}"
    )


def resolve(name: Any) -> AgentEntry:
    """The agent ``name`` stands for, or a one-line ConfigError naming it and what was
    expected. Imports what it names (plugins must be importable wherever runs are played)."""
    name = canonical(name)
    if not isinstance(name, str) or not name or any(c.isspace() or c == "," for c in name):
        raise ConfigError(f"agent {shown(name)} is not allowed; use one of: {known_names()}")
    if name in LEARNERS:
        return AgentEntry(name, "soda", "discrete" if name == "A0" else "options")
    if name in SB3_AGENTS:
        return AgentEntry(name, "sb3", SB3_AGENTS[name][1])
    if not _LOAD.get():
        return _unloaded(name)
    cached = _RESOLVED.get(name)
    if cached is None:
        cached = _RESOLVED[name] = _resolve_imported(name)
    return cached


_RESOLVED: dict[str, AgentEntry] = {}


def bind(
    agent: str | AgentEntry,
    *,
    layout: str,
    hyperparameters: Mapping[str, Any] | None = None,
    baselines_release: int = BASELINES_RELEASE,
) -> AgentEntry:
    """The complete entry of a run of ``agent`` in ``layout`` (see :class:`AgentEntry`): its
    hyperparameters (an imported agent's are ``hyperparameters``, the experiment's; a shipped
    baseline's its ``baselines/`` entry for the layout's env id, as ``baselines_release``
    shipped it) checked against its class or factory, and its env factory. A bad name or
    setting is a one-line ConfigError."""
    entry = agent if isinstance(agent, AgentEntry) else resolve(agent)
    if entry.bound:
        if hyperparameters is not None:
            raise ConfigError(
                f"agent {entry.name!r} is bound to its hyperparameters already; give them to "
                "bind(), not beside a bound entry"
            )
        return entry
    given = dict(hyperparameters or {})
    if given and not entry.imported:
        where = "baselines/ (see baselines/README.md)" if entry.kind == "sb3" else "its config"
        raise ConfigError(
            f"agent {entry.name!r} takes no hyperparameters here: its settings are in {where}; "
            "hyperparameters are for agents given by import path or entry point"
        )
    if entry.kind == "soda":
        return replace(entry, hyperparameters=MappingProxyType({}))
    target = entry.target
    if entry.imported:
        params = check_hyperparams(entry, given)
    else:  # a shipped baseline: its class and its baselines/ entry
        import stable_baselines3 as sb3

        target = getattr(sb3, SB3_AGENTS[entry.name][0])
        params = hyperparams(entry.name, sb3_env_id(layout), release=baselines_release)
    if entry.kind == "sb3":
        model_kwargs = {k: v for k, v in params.items() if k not in ("policy", "n_envs")}
        if not entry.imported:
            check_shipped(entry.name, model_kwargs, target)
        check_values(entry.name, model_kwargs, target)
        params = with_schedules(params)
    return replace(
        entry,
        target=target,
        hyperparameters=MappingProxyType(params),
        make_env=functools.partial(make_env, entry.space, env_id=sb3_env_id(layout)),
    )


def _split_space(name: str) -> tuple[str, str]:
    where, at, space = name.rpartition("@")
    if not at:
        return name, "discrete"
    if space not in SPACES:
        raise ConfigError(
            f"agent {name!r}: the env @{space} is not allowed; end the name in one of "
            f"{', '.join('@' + s for s in SPACES)} (or nothing: @discrete)"
        )
    return where, space


def _unloaded(name: str) -> AgentEntry:
    where, space = _split_space(name)
    if ":" in where:
        module_name, _, attr = where.partition(":")
        if not module_name or not attr:
            raise ConfigError(f"agent {name!r} is not MODULE:ATTR or FILE.py:ATTR")
    return AgentEntry(name, "unloaded", space, imported=True)


def _resolve_imported(name: str) -> AgentEntry:
    where, space = _split_space(name)
    if ":" in where:
        obj = _import_object(name, where)
    else:
        eps = {ep.name: ep for ep in _entry_points()}
        if where not in eps:
            raise ConfigError(f"unknown agent {name!r}; use one of: {known_names()}")
        try:
            obj = eps[where].load()
        except IMPORT_FAILURES as err:
            raise ConfigError(
                f"agent {name!r}: loading the {ENTRY_POINT_GROUP} entry point "
                f"{eps[where].value!r} failed ({_one_line(err)})"
            ) from None
    if _is_sb3_class(obj):
        return AgentEntry(name, "sb3", space, obj, imported=True)
    check_factory(name, obj)
    return AgentEntry(name, "plugin", space, obj, imported=True)


# What an agent's module may raise while it is imported, all of it reported as the agent's
# failure in one line: a module that calls sys.exit() (or raises KeyboardInterrupt) must not
# end soda-bench without a word.
IMPORT_FAILURES = (Exception, SystemExit, KeyboardInterrupt)


def _entry_points() -> list[Any]:
    return list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))


def _import_object(name: str, where: str) -> Any:
    module_name, _, attr = where.partition(":")
    if not module_name or not attr:
        raise ConfigError(f"agent {name!r} is not MODULE:ATTR or FILE.py:ATTR")
    try:
        if module_name.endswith(".py"):
            module = _import_file(name, Path(module_name))
        else:
            module = importlib.import_module(module_name)
    except ConfigError:
        raise
    except ModuleNotFoundError as err:
        if err.name and module_name.split(".")[0] == err.name.split(".")[0]:
            raise ConfigError(
                f"agent {name!r}: no module named {err.name!r} (is it installed, or on "
                "PYTHONPATH, wherever runs are played?)"
            ) from None
        raise ConfigError(f"agent {name!r}: importing {module_name!r} failed ({err})") from None
    except IMPORT_FAILURES as err:
        raise ConfigError(
            f"agent {name!r}: importing {module_name!r} failed ({_one_line(err)})"
        ) from None
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"agent {name!r}: {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def _import_file(name: str, path: Path) -> Any:
    """A module from a source file, imported once under a name derived from its path."""
    path = path.expanduser().resolve()
    if not path.is_file():
        raise ConfigError(f"agent {name!r}: the file {str(path)!r} does not exist")
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:12]
    key = f"_soda_bench_plugin_{path.stem}_{digest}"
    if key in sys.modules:
        return sys.modules[key]
    spec = importlib.util.spec_from_file_location(key, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"agent {name!r}: {str(path)!r} is not a Python source file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module  # before exec: dataclasses and pickling look the module up
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[key]
        raise
    return module


def _is_sb3_class(obj: Any) -> bool:
    # A class built on SB3 imported SB3 already: no need to pay its import otherwise.
    base = sys.modules.get("stable_baselines3.common.base_class")
    return isinstance(obj, type) and base is not None and issubclass(obj, base.BaseAlgorithm)


def check_factory(name: str, obj: Any) -> None:
    """Refuse an object that cannot be called as ``make(env, *, seed, budget_steps, gng)``."""
    what = (
        f"agent {name!r}: {_describe(obj)} is neither a stable-baselines3 algorithm class (a "
        "subclass of BaseAlgorithm) nor an agent factory make(env, *, seed, budget_steps, gng) "
        f"returning an object with learn(callback) (see {PLUGIN_DOCS})"
    )
    if not callable(obj):
        raise ConfigError(what)
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return  # a builtin or extension callable: it is checked when it is called
    try:
        sig.bind(None, **dict.fromkeys(FACTORY_KEYWORDS))
    except TypeError as err:
        raise ConfigError(f"{what}; calling it that way fails: {err}") from None


def check_hyperparams(entry: AgentEntry, params: Any) -> dict[str, Any]:
    """``params`` as the keyword arguments of an imported agent, or a ConfigError naming the
    ones its class or factory does not take."""
    if not isinstance(params, dict) or not all(isinstance(k, str) for k in params):
        raise ConfigError(
            f"hyperparams[{entry.name!r}]={shown(params)} is not allowed; use a mapping of "
            "hyperparameter names to values"
        )
    if entry.kind == "sb3":
        params = dict(params)
        check_schedules(params, where=f"hyperparams[{entry.name!r}]")
        read_policy_kwargs(params, where=f"hyperparams[{entry.name!r}]")
        read_normalize(params, where=f"hyperparams[{entry.name!r}]")
    if entry.target is None:  # unloaded: checked where the agent is imported to run
        return dict(params)
    if entry.kind == "sb3":
        taken, kwargs = sb3_parameters(entry.target), False
    else:
        try:
            parameters = inspect.signature(entry.target).parameters
        except (TypeError, ValueError):
            return dict(params)
        taken = set(parameters) - set(FACTORY_KEYWORDS)
        taken -= {next(iter(parameters), "")}  # the env
        kwargs = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values())
    runner_keys = {"policy", "n_envs"} if entry.kind == "sb3" else set()  # train_sb3 takes these
    unknown = sorted(set(params) - taken - runner_keys)
    if unknown and not kwargs:
        raise ConfigError(
            f"agent {entry.name!r}: unknown hyperparameter(s) {unknown}; "
            f"{_describe(entry.target)} takes {sorted(taken)}"
        )
    return dict(params)


def _describe(obj: Any) -> str:
    if inspect.ismodule(obj):
        return f"the module {obj.__name__}"
    qual = getattr(obj, "__qualname__", None)
    if isinstance(qual, str):
        return f"{getattr(obj, '__module__', None) or '?'}.{qual}"
    return f"a {type(obj).__name__} ({shown(obj)})"


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0][:200]}" if text else type(err).__name__
