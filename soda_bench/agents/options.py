"""SODA's control laws and options (Table 1, spec §5), over any :class:`AgentEnv`.

* Trajectory-following on a_k: repeat a_k while the winner is unchanged; it also stops on a
  collision, at its step cap, or when the episode ends.
* Hill-climbing on f_ds (ds = the winner when it starts): probe each A0 action — execute it,
  read f_ds, execute its reverse — and take the best while some probe raised f_ds. Probes and
  reverses are real, rewarded steps. A probe that collided did not move: it is not reversed and
  counts as Δ = −∞. A probe that ends the episode (reaches the goal) ends the option.
  ``OptionConfig.hc_rule="first_choice"`` climbs another way for a robot whose probes do not
  come back (:meth:`OptionRunner.hill_climb`).
* An A1 option is TF(a_k) then HC on the winner TF ended in. An A0 "option" is one primitive
  step. Either reports τ, ρ = Σ γ^i r_i, the primitive actions and poses, and why it ended.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

from ..errors import ConfigError
from ..protocol import NUM_ACTIONS, REVERSE
from .checks import check_bool, check_int, check_number, shown
from .features import FeatureMap
from .interface import AgentEnv, scan_to_mm

# Why a control law or option ended.
WINNER_CHANGED = "winner_changed"
COLLISION = "collision"
TF_CAP = "tf_cap"
CONVERGED = "converged"
HC_CAP = "hc_cap"
EPISODE_END = "episode_end"
PRIMITIVE = "primitive"

HcRule = Literal["steepest", "first_choice"]
HC_RULES: tuple[HcRule, ...] = ("steepest", "first_choice")
CLIMB_FIELDS = ("hc_margin", "hc_rule")  # how the paper's hill-climbing climbs


@dataclass(frozen=True)
class OptionConfig:
    """Control-law settings (spec §5 decisions).

    Args:
        tf_max_steps: primitive steps after which trajectory-following gives up (a TF that
            turns in place may never change the winner).
        hc_max_steps: primitive steps (probes included) after which hill-climbing stops; it
            is checked between probes, never between a probe and its reverse.
        initial_hill_climb: hill-climb once at the start of each episode before the first
            decision (off: the first decision is taken at the start pose).
        hc_margin: how much a probe must raise the activation to count as a climb (0, the
            paper's: any rise). Where a probe and its reverse do not return the robot exactly
            (MuJoCo's dynamics, the challenge), their residual raises some activation in most
            rounds and a climb with no margin wanders (docs/physics.md); in [0, 1].
        hc_rule: how a climb chooses its moves. ``"steepest"`` (the paper's): probe all
            four actions, reversing each, then take the one that raised the activation most.
            ``"first_choice"``: take the first probe that raises the activation above the
            reading where the last kept move left the robot (by more than ``hc_margin``),
            and keep it (no reverse, no separate move); reverse the others. Where a probe's
            reverse does not return the robot (MuJoCo's dynamics), the paper's climb
            mistakes a probe that undoes the previous reverse's residual for a climb, then
            moves from elsewhere: its climbs cycle and run to their cap; a first-choice
            climb keeps only measured rises, so its kept readings only rise
            (docs/physics.md, docs/agent.md).
    """

    tf_max_steps: int = 400
    hc_max_steps: int = 500
    initial_hill_climb: bool = False
    hc_margin: float = 0.0
    hc_rule: HcRule = "steepest"

    def __post_init__(self) -> None:
        for name in ("tf_max_steps", "hc_max_steps"):
            object.__setattr__(self, name, check_int(name, getattr(self, name), lo=1))
        hc = check_bool("initial_hill_climb", self.initial_hill_climb)
        object.__setattr__(self, "initial_hill_climb", hc)
        m = check_number(
            "hc_margin", self.hc_margin, lo=0.0, hi=1.0, allowed="an activation rise in [0, 1]"
        )
        object.__setattr__(self, "hc_margin", m)
        if not isinstance(self.hc_rule, str) or self.hc_rule not in HC_RULES:
            raise ConfigError(
                f"hc_rule={shown(self.hc_rule)} is not allowed; use one of {HC_RULES}"
            )

    def climb_off_paper(self) -> dict[str, tuple[Any, Any]]:
        """The climb settings off the paper's climb (the fields' defaults): {name: (value,
        the paper's)}. A learner with climbs of its own (A2) refuses them."""
        paper = {f.name: f.default for f in fields(self) if f.name in CLIMB_FIELDS}
        return {k: (getattr(self, k), v) for k, v in paper.items() if getattr(self, k) != v}


@dataclass
class OptionResult:
    """One decision's worth of primitive steps."""

    tau: int = 0  # primitive steps
    rho: float = 0.0  # discounted reward over them
    actions: list[int] = field(default_factory=list)
    poses: list[Any] = field(default_factory=list)  # after each step, as the env reports them
    collisions: int = 0
    reason: str = ""  # why the option ended
    tf_reason: str = ""  # why its trajectory-following part ended (A1 options)
    tf_tau: int = 0  # primitive steps of its trajectory-following part (A1 options)
    learned_tau: int = 0  # of its climb, the steps A2's learned policy chose (not probes)
    winner: int = -1  # the SMDP state it ended in
    terminated: bool = False
    truncated: bool = False

    @property
    def episode_over(self) -> bool:
        return self.terminated or self.truncated


class OptionRunner:
    """Runs control laws in ``env`` and tracks the current scan and winner."""

    def __init__(
        self,
        env: AgentEnv,
        features: FeatureMap,
        *,
        gamma: float = 1.0,
        config: OptionConfig | None = None,
    ) -> None:
        self.env = env
        self.features = features
        self.gamma = float(gamma)
        self.config = config or OptionConfig()
        self.x = np.zeros(features.W.shape[1])
        self.pose: Any = None
        self._out = OptionResult()
        # When a list: every scan of the episode (the start's, then one after each step), for
        # a learner that keeps its demonstrations (A1A0, :mod:`.bootstrap`).
        self.scan_log: list[np.ndarray] | None = None

    # ------------------------------------------------------------------ steps
    def reset(self, *, seed: int | None = None) -> int:
        """Start an episode; the winner at the start pose."""
        self.x = scan_to_mm(self.env.reset(seed=seed))
        if self.x.shape != self.features.W.shape[1:]:
            raise ConfigError(
                f"the env's scans have shape {self.x.shape}; the GNG's prototypes expect "
                f"{self.features.W.shape[1:]} (one value per beam, metres from the env)"
            )
        self.pose = getattr(self.env, "pose", None)
        if self.scan_log is not None:
            self.scan_log.append(self.x)
        return self.features.winner(self.x)

    def winner(self) -> int:
        return self.features.winner(self.x)

    def act(self, a: int, out: OptionResult) -> Any:
        """One primitive step of ``a``, added to ``out``; the env's transition."""
        tr = self.env.step(a)
        out.rho += self.gamma**out.tau * tr.reward if self.gamma != 1.0 else tr.reward
        out.tau += 1
        out.actions.append(a)
        out.poses.append(tr.pose)
        out.collisions += bool(tr.collided)
        out.terminated = bool(tr.terminated)
        out.truncated = bool(tr.truncated)
        self.x = scan_to_mm(tr.scan)
        self.pose = tr.pose
        if self.scan_log is not None:
            self.scan_log.append(self.x)
        return tr

    def finish(self, out: OptionResult, reason: str) -> OptionResult:
        """``out`` ended for ``reason``, in the winner where the robot now is."""
        out.reason = reason
        out.winner = self.features.winner(self.x)
        return out

    # ------------------------------------------------------------------ control laws
    def trajectory_follow(self, a: int, out: OptionResult | None = None) -> OptionResult:
        """Repeat ``a`` until the winner changes, a collision, the cap or the episode's end."""
        out = OptionResult() if out is None else out
        w = self.features.winner(self.x)
        for _ in range(self.config.tf_max_steps):
            tr = self.act(a, out)
            if out.episode_over:
                return self.finish(out, EPISODE_END)
            if tr.collided:
                return self.finish(out, COLLISION)
            if self.features.winner(self.x) != w:
                return self.finish(out, WINNER_CHANGED)
        return self.finish(out, TF_CAP)

    def hill_climb(self, out: OptionResult | None = None) -> OptionResult:
        """Climb the activation of the current winner by probe-and-reverse gradient steps,
        by the config's ``hc_rule``."""
        out = OptionResult() if out is None else out
        if self.config.hc_rule == "first_choice":
            return self._climb_first_choice(out)
        feats = self.features
        ds = feats.winner(self.x)
        cap = out.tau + self.config.hc_max_steps
        while True:
            best, best_delta = -1, self.config.hc_margin
            for j in range(NUM_ACTIONS):
                if out.tau >= cap:
                    return self.finish(out, HC_CAP)
                before = feats.activation(self.x, ds)
                tr = self.act(j, out)
                if out.episode_over:
                    return self.finish(out, EPISODE_END)
                if tr.collided:
                    continue  # it did not move: Δ = −∞, nothing to reverse
                delta = feats.activation(self.x, ds) - before
                self.act(REVERSE[j], out)  # always: the cap never strands a probe
                if out.episode_over:
                    return self.finish(out, EPISODE_END)
                if delta > best_delta:
                    best, best_delta = j, delta
            if best < 0:
                return self.finish(out, CONVERGED)
            if out.tau >= cap:
                return self.finish(out, HC_CAP)
            self.act(best, out)
            if out.episode_over:
                return self.finish(out, EPISODE_END)

    def _climb_first_choice(self, out: OptionResult) -> OptionResult:
        """``hc_rule="first_choice"``: probe the actions in turn (the last kept one first,
        the others in the paper's order); keep the first whose reading beats ``kept``, the
        reading where the last kept move left the robot, by more than the margin; reverse
        the others. Converged when a round keeps none. ``kept`` is never re-read after a
        reverse: a reverse that does not come back must not lower the bar the next probe is
        judged by."""
        feats = self.features
        ds = feats.winner(self.x)
        cap = out.tau + self.config.hc_max_steps
        kept = feats.activation(self.x, ds)
        first = 0
        while True:
            moved = False
            for i in range(NUM_ACTIONS):
                # the last kept action, then the others in the paper's order
                j = first if i == 0 else i - 1 + (i - 1 >= first)
                if out.tau >= cap:
                    return self.finish(out, HC_CAP)
                tr = self.act(j, out)
                if out.episode_over:
                    return self.finish(out, EPISODE_END)
                if tr.collided:
                    continue  # as the paper's: it did not move, nothing to reverse
                now = feats.activation(self.x, ds)
                if now > kept + self.config.hc_margin:
                    kept, first, moved = now, j, True
                    break
                self.act(REVERSE[j], out)  # always: the cap never strands a probe
                if out.episode_over:
                    return self.finish(out, EPISODE_END)
            if not moved:
                return self.finish(out, CONVERGED)

    # ------------------------------------------------------------------ options
    def option(self, k: int, *, climb: Any = None) -> OptionResult:
        """A1 option k: trajectory-follow on a_k, then hill-climb on the new winner (with
        ``climb(runner, out)`` in place of :meth:`hill_climb` where given: A2's learned climb)."""
        out = self.trajectory_follow(k)
        out.tf_reason, out.tf_tau = out.reason, out.tau
        if out.episode_over:
            return out
        return self.hill_climb(out) if climb is None else climb(self, out)

    def primitive(self, a: int) -> OptionResult:
        """The one-step option of the A0 condition."""
        out = OptionResult()
        self.act(a, out)
        return self.finish(out, EPISODE_END if out.episode_over else PRIMITIVE)

    def run(self, condition: str, k: int) -> OptionResult:
        if condition == "A1":
            return self.option(k)
        if condition == "A0":
            return self.primitive(k)
        raise ConfigError(f"condition={condition!r} is not allowed; use 'A0' or 'A1'")
