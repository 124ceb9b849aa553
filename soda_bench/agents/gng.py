"""Equilibrium Growing Neural Gas (Fritzke 1995, with SODA's growth rule; spec §5).

Per input x (scans in millimetres):

1. find the nearest unit q1 and the second nearest q2; connect them with age 0;
2. age every other edge of q1 by one;
3. add ‖x − w_q1‖² to q1's accumulated error;
4. move q1 toward x by e_b and each of its neighbours (q2 included) by e_n;
5. delete edges older than a_max, then the units they left without edges;
6. every λ inputs, only if the mean accumulated error exceeds the threshold, insert a unit
   halfway between the max-error unit q and its max-error neighbour f, splitting their edge,
   scale E(q) and E(f) by (1 − α) and give the new unit the new E(q);
7. scale every unit's error by (1 − β).

Unit indices are positions: a deleted unit's successors shift down by one and a new unit is
appended, so that this fast version and the plain reference in ``tests/`` agree index by index.
Distances and the mean error are summed in numpy's order, so the two agree bit for bit.
"""

from __future__ import annotations

import io
import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, NamedTuple, cast

import numpy as np

from ..atomic import write_with
from ..envs.config import NUM_BEAMS
from ..errors import ConfigError, StoreError
from ..jit import compiled
from .checks import check_int, check_number, shown

FORMAT = "soda_bench.gng"
FORMAT_VERSION = 1

# The growth threshold of the `calibrated` configuration (mm², mean accumulated error), chosen
# with `soda-bench gng calibrate` so that T-maze networks settle near 45-50 units; see
# docs/agent.md for the measurement.
CALIBRATED_THRESHOLD = 2.2e9


@dataclass(frozen=True)
class GNGConfig:
    """Equilibrium-GNG constants; the defaults are the paper's (§4), in millimetres."""

    name: str = "literal"
    lam: int = 2000  # insertion period λ (inputs)
    alpha: float = 0.05  # error reduction of q and f on insertion
    beta: float = 0.0005  # error decay per input
    eps_b: float = 0.05  # winner's step
    eps_n: float = 0.0006  # neighbours' step
    age_max: int = 100
    error_threshold: float = 37_500.0  # grow only while the mean accumulated error exceeds it

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ConfigError(f"GNG name={shown(self.name)} is not allowed; use a non-empty string")
        for name in ("lam", "age_max"):
            object.__setattr__(self, name, check_int(f"GNG {name}", getattr(self, name), lo=1))
        for name in ("alpha", "beta", "eps_b", "eps_n"):
            v = check_number(
                f"GNG {name}", getattr(self, name), lo=0.0, hi=1.0, allowed="a number in [0, 1]"
            )
            object.__setattr__(self, name, v)
        v = check_number(
            "GNG error_threshold", self.error_threshold, lo=0.0, allowed="a finite number >= 0"
        )
        object.__setattr__(self, "error_threshold", v)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> GNGConfig:
        """The inverse of :meth:`to_json`; ConfigError says what is wrong."""
        try:
            data = json.loads(text)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"the GNG config is not JSON ({err})") from None
        if not isinstance(data, dict):
            raise ConfigError(f"the GNG config must be a JSON object of fields, got {shown(data)}")
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ConfigError(
                f"unknown GNG config fields {sorted(unknown)}; known: {sorted(known)}"
            )
        return cls(**data)


PRESETS = {
    "literal": GNGConfig(name="literal"),
    "calibrated": GNGConfig(name="calibrated", error_threshold=CALIBRATED_THRESHOLD),
}


def gng_config(name: str, **overrides: Any) -> GNGConfig:
    """A named configuration (``literal`` or ``calibrated``), optionally with overrides."""
    if not isinstance(name, str) or name not in PRESETS:
        raise ConfigError(f"unknown GNG configuration {name!r}; use one of {sorted(PRESETS)}")
    base = asdict(PRESETS[name])
    unknown = sorted(set(overrides) - set(base))
    if unknown:
        raise ConfigError(f"unknown GNG config fields {unknown}; known: {sorted(base)}")
    base.update(overrides)
    return GNGConfig(**base)


# ---------------------------------------------------------------------------- compiled core
#
# Why compiled: an input costs the distances to every unit plus a few row updates, and the
# compiled walk (soda_bench.agents.walk) needs an update it can call per step with no Python in
# between. The network lives in preallocated arrays (``GNGArrays``) of a fixed capacity; units
# 0..n-1 are the live ones. Prototypes are kept twice, as rows (``W``: the row updates) and as
# columns (``WT``: the distance loop, whose inner loop over units vectorises); every write goes
# to both, so they always hold the same bits.

_jit = compiled()
_alloc = compiled(allocates=True)

# GNGArrays.counters
C_UNITS, C_T, C_INSERTIONS, C_DELETIONS = range(4)
# GNGArrays.fparams and iparams
F_EPS_B, F_EPS_N, F_KEEP_ALPHA, F_KEEP_BETA, F_THRESHOLD = range(5)
I_LAM, I_AGE_MAX = range(2)
# the rows of a summation plan: (op, lo, length)
_LEAF, _ADD = 0, 1
_PW_BLOCK = 128  # numpy's PW_BLOCKSIZE: blocks up to this length are summed without splitting


class GNGArrays(NamedTuple):
    """A network as the compiled code takes it; ``counters[C_UNITS]`` units are live.

    Attributes:
        W: (cap, D) prototypes as rows.
        WT: (D, cap) the same prototypes as columns.
        E: (cap,) accumulated errors.
        ages: (cap, cap) symmetric edge ages, -1 where there is no edge.
        counters: int64 units, inputs seen, insertions, deletions.
        fparams: eps_b, eps_n, 1 - alpha, 1 - beta, the error threshold.
        iparams: lam, age_max.
        plan: (m, 3) numpy's summation order for D terms (see :func:`pairwise_plan`).
        dist, acc, stack, nbrs: scratch: the distances, the 8 running sums of a block, the
            partial sums of the plan, q1's neighbours.
    """

    W: np.ndarray
    WT: np.ndarray
    E: np.ndarray
    ages: np.ndarray
    counters: np.ndarray
    fparams: np.ndarray
    iparams: np.ndarray
    plan: np.ndarray
    dist: np.ndarray
    acc: np.ndarray
    stack: np.ndarray
    nbrs: np.ndarray


@_jit
def plan_rows(n: int) -> int:
    """An upper bound on the rows :func:`pairwise_plan` writes for ``n`` terms."""
    return 2 * (n // 32) + 4


@_alloc
def pairwise_plan(n: int, plan: np.ndarray) -> tuple[int, int]:
    """numpy's pairwise summation of ``n`` terms as a postfix program: rows (op, lo, length),
    a leaf block summed as numpy sums up to 128 terms, or the sum of the two results before it.
    Returns (rows written, stack depth needed).

    Distances and the mean error are summed in exactly numpy's order so that they carry the
    same bits as the reference's ``np.sum((x - w) ** 2)`` and ``np.mean(E)``: the same q1 and q2
    always (ties included), the same errors and the same growth decisions.
    """
    todo = np.empty((64, 3), dtype=np.int64)  # (lo, length, halves already queued)
    todo[0, 0], todo[0, 1], todo[0, 2] = 0, n, 0
    top, m, depth, live = 1, 0, 0, 0
    while top > 0:
        top -= 1
        lo, ln, split = todo[top, 0], todo[top, 1], todo[top, 2]
        if split or ln <= _PW_BLOCK:
            plan[m, 0] = _ADD if split else _LEAF
            plan[m, 1], plan[m, 2] = lo, ln
            m += 1
            live += -1 if split else 1
            depth = max(depth, live)
            continue
        half = ln // 2
        half -= half % 8  # numpy keeps the first half a multiple of its unroll
        todo[top, 2] = 1  # popped again after both halves: their sum
        todo[top + 1, 0], todo[top + 1, 1], todo[top + 1, 2] = lo + half, ln - half, 0
        todo[top + 2, 0], todo[top + 2, 1], todo[top + 2, 2] = lo, half, 0
        top += 3
    return m, depth


@_alloc
def _leaf_sum(a: np.ndarray, lo: int, n: int) -> float:
    # numpy's pairwise_sum of n <= 128 terms: 8 running sums combined as a tree, then the rest.
    if n < 8:
        res = -0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r = a[lo : lo + 8].copy()
    end = lo + n - n % 8
    for i in range(lo + 8, end, 8):
        for k in range(8):
            r[k] += a[i + k]
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for i in range(end, lo + n):
        res += a[i]
    return res


@_alloc
def pairwise_sum(a: np.ndarray, n: int) -> float:
    """``np.sum(a[:n])``, bit for bit."""
    plan = np.empty((plan_rows(n), 3), dtype=np.int64)
    m, depth = pairwise_plan(n, plan)
    stack = np.empty(depth + 1)
    sp = 0
    for r in range(m):
        if plan[r, 0] == _LEAF:
            stack[sp] = _leaf_sum(a, plan[r, 1], plan[r, 2])
            sp += 1
        else:
            sp -= 1
            stack[sp - 1] = stack[sp - 1] + stack[sp]
    return stack[0]


@_jit
def _leaf_sq(WT, n, x, lo, ln, acc, out):
    # _leaf_sum of the terms (x_i - w_i)^2, i in [lo, lo + ln), for all n units at once.
    if ln < 8:
        for u in range(n):
            out[u] = -0.0
        for i in range(lo, lo + ln):
            xi = x[i]
            col = WT[i]
            for u in range(n):
                d = xi - col[u]
                out[u] += d * d
        return
    for k in range(8):
        xk = x[lo + k]
        col = WT[lo + k]
        a = acc[k]
        for u in range(n):
            d = xk - col[u]
            a[u] = d * d
    end = lo + ln - ln % 8
    for i in range(lo + 8, end, 8):
        for k in range(8):
            xk = x[i + k]
            col = WT[i + k]
            a = acc[k]
            for u in range(n):
                d = xk - col[u]
                a[u] += d * d
    for u in range(n):
        out[u] = ((acc[0, u] + acc[1, u]) + (acc[2, u] + acc[3, u])) + (
            (acc[4, u] + acc[5, u]) + (acc[6, u] + acc[7, u])
        )
    for i in range(end, lo + ln):
        xi = x[i]
        col = WT[i]
        for u in range(n):
            d = xi - col[u]
            out[u] += d * d


@_jit
def sq_distances(net: GNGArrays, x: np.ndarray) -> None:
    """``np.sum((x - w) ** 2)`` for every live unit w into ``net.dist``, bit for bit.

    This is the one definition of the GNG's distance: the step, :meth:`EquilibriumGNG.
    nearest_two` and the compiled walk all come here.
    """
    n = net.counters[C_UNITS]
    plan, stack = net.plan, net.stack
    sp = 0
    for r in range(plan.shape[0]):
        if plan[r, 0] == _LEAF:
            _leaf_sq(net.WT, n, x, plan[r, 1], plan[r, 2], net.acc, stack[sp])
            sp += 1
        else:
            sp -= 1
            a, b = stack[sp - 1], stack[sp]
            for u in range(n):
                a[u] = a[u] + b[u]
    d = net.dist
    s = stack[0]
    for u in range(n):
        d[u] = s[u]


@_jit
def nearest_two(net: GNGArrays, x: np.ndarray) -> tuple[int, int]:
    """The nearest and second-nearest live units to ``x``, the lower index first among equal
    distances (the reference's sort by (distance, index)); leaves the distances in ``dist``."""
    sq_distances(net, x)
    d = net.dist
    q1, q2 = 0, 1
    if d[1] < d[0]:
        q1, q2 = 1, 0
    for u in range(2, net.counters[C_UNITS]):
        if d[u] < d[q1]:
            q1, q2 = u, q1
        elif d[u] < d[q2]:
            q2 = u
    return q1, q2


@_jit
def _set_row(net: GNGArrays, u: int, j: int, v: float) -> None:
    net.W[u, j] = v
    net.WT[j, u] = v


@_alloc  # slice copies (numba allocates a temporary for them); a deletion is rare
def _delete(net: GNGArrays, r: int) -> None:
    # Remove unit r: its successors shift down one place (indices are positions).
    n = net.counters[C_UNITS]
    W, WT, E, ages = net.W, net.WT, net.E, net.ages
    for u in range(r, n - 1):
        W[u] = W[u + 1]
        E[u] = E[u + 1]
    for j in range(WT.shape[0]):
        col = WT[j]
        for u in range(r, n - 1):
            col[u] = col[u + 1]
    for i in range(n):
        row = ages[i]
        for u in range(r, n - 1):
            row[u] = row[u + 1]
    for i in range(r, n - 1):
        ages[i, : n - 1] = ages[i + 1, : n - 1]
    net.counters[C_UNITS] = n - 1
    net.counters[C_DELETIONS] += 1


@_jit
def _insert(net: GNGArrays) -> None:
    # A new unit halfway between the max-error unit q and its max-error neighbour f, on the
    # edge q-f split in two; lower indices win ties (numpy's argmax, the reference's max).
    n = net.counters[C_UNITS]
    if n == net.E.shape[0]:
        raise ValueError("GNG capacity exhausted (reserve units before a compiled run)")
    E, ages = net.E, net.ages
    q = 0
    for u in range(1, n):
        if E[u] > E[q]:
            q = u
    f = -1
    for u in range(n):
        if ages[q, u] >= 0 and (f < 0 or E[u] > E[f]):
            f = u
    if f < 0:
        raise ValueError("GNG insertion: the max-error unit has no neighbour")
    for j in range(net.W.shape[1]):
        _set_row(net, n, j, 0.5 * (net.W[q, j] + net.W[f, j]))
    for u in range(n + 1):
        ages[n, u] = -1
        ages[u, n] = -1
    ages[q, f] = ages[f, q] = -1
    ages[q, n] = ages[n, q] = 0
    ages[f, n] = ages[n, f] = 0
    keep = net.fparams[F_KEEP_ALPHA]
    E[q] *= keep
    E[f] *= keep
    E[n] = E[q]
    net.counters[C_UNITS] = n + 1
    net.counters[C_INSERTIONS] += 1


@_jit
def gng_step(net: GNGArrays, x: np.ndarray) -> None:
    """Adapt to one input (float64, millimetres): the module docstring's steps 1-7."""
    eps_b, eps_n = net.fparams[F_EPS_B], net.fparams[F_EPS_N]
    age_max = net.iparams[I_AGE_MAX]
    W, E, ages, nbrs = net.W, net.E, net.ages, net.nbrs
    q1, q2 = nearest_two(net, x)
    n = net.counters[C_UNITS]
    # q1's neighbours (q2 included): age their edges, (re)connect q1-q2 at age 0.
    m = 0
    expired = False
    row = ages[q1]
    for u in range(n):
        if row[u] >= 0 or u == q2:
            age = 0 if u == q2 else row[u] + 1
            row[u] = age
            ages[u, q1] = age
            nbrs[m] = u
            m += 1
            expired |= age > age_max
    E[q1] += net.dist[q1]
    for j in range(W.shape[1]):
        w = W[q1, j]
        _set_row(net, q1, j, w + eps_b * (x[j] - w))
    for k in range(m):
        u = nbrs[k]
        for j in range(W.shape[1]):
            w = W[u, j]
            _set_row(net, u, j, w + eps_n * (x[j] - w))
    if expired:
        # Drop the expired edges, then the units they left without any edge, highest index
        # first: a deletion shifts only the units above it, and never isolates another.
        e = 0
        for k in range(m):
            u = nbrs[k]
            if row[u] > age_max:
                row[u] = -1
                ages[u, q1] = -1
                nbrs[e] = u
                e += 1
        for k in range(e - 1, -1, -1):
            u = nbrs[k]
            lonely = True
            for v in range(net.counters[C_UNITS]):
                if ages[u, v] >= 0:
                    lonely = False
                    break
            if lonely:
                _delete(net, u)
    net.counters[C_T] += 1
    n = net.counters[C_UNITS]
    lam = net.iparams[I_LAM]
    if net.counters[C_T] % lam == 0 and pairwise_sum(E, n) / n > net.fparams[F_THRESHOLD]:
        _insert(net)
        n += 1
    keep = net.fparams[F_KEEP_BETA]
    for u in range(n):
        E[u] *= keep


@_jit
def gng_run(net: GNGArrays, xs: np.ndarray) -> None:
    """:func:`gng_step` on each row of ``xs`` in turn."""
    for i in range(xs.shape[0]):
        gng_step(net, xs[i])


_SPARE_UNITS = 14  # room to grow before the first reallocation


class EquilibriumGNG:
    """The network: ``W`` prototypes (n, D), ``E`` errors (n,), symmetric edge ``ages`` (n, n),
    -1 where there is no edge; ``t`` inputs seen, ``insertions`` and ``deletions`` so far.

    ``W``, ``E`` and ``ages`` are views of the live part of the compiled arrays (``W`` is
    read-only: the compiled code keeps a second copy of it). :meth:`step` adapts to one input,
    :meth:`fit` to many in one compiled call; a compiled loop of its own calls :func:`gng_step`
    on :meth:`arrays`.
    """

    def __init__(self, config: GNGConfig, initial: np.ndarray) -> None:
        if not isinstance(config, GNGConfig):
            raise ConfigError(f"config={shown(config)} is not allowed; use a GNGConfig")
        initial = np.array(initial, dtype=np.float64)
        if (
            initial.ndim != 2
            or initial.shape[0] != 2
            or initial.shape[1] < 1
            or not np.isfinite(initial).all()
        ):
            raise ConfigError(f"initial units must be a finite (2, D) array, got {initial.shape}")
        self.config = config
        dim = initial.shape[1]
        plan = np.zeros((plan_rows(dim), 3), dtype=np.int64)
        rows, depth = pairwise_plan(dim, plan)
        self._plan = plan[:rows].copy()
        self._depth = depth
        fparams = np.array(
            [
                config.eps_b,
                config.eps_n,
                1.0 - config.alpha,
                1.0 - config.beta,
                config.error_threshold,
            ],
            dtype=np.float64,
        )
        iparams = np.array([config.lam, config.age_max], dtype=np.int64)
        self._net = self._allocate(dim, 2 + _SPARE_UNITS, fparams, iparams)
        self._net.W[:2] = initial
        self._net.WT[:, :2] = initial.T
        self._net.counters[C_UNITS] = 2

    def _allocate(
        self, dim: int, capacity: int, fparams: np.ndarray, iparams: np.ndarray
    ) -> GNGArrays:
        return GNGArrays(
            W=np.zeros((capacity, dim)),
            WT=np.zeros((dim, capacity)),
            E=np.zeros(capacity),
            ages=np.full((capacity, capacity), -1, dtype=np.int64),
            counters=np.zeros(4, dtype=np.int64),
            fparams=fparams,
            iparams=iparams,
            plan=self._plan,
            dist=np.empty(capacity),
            acc=np.empty((8, capacity)),
            stack=np.empty((self._depth, capacity)),
            nbrs=np.empty(capacity, dtype=np.int64),
        )

    @classmethod
    def from_arrays(
        cls,
        config: GNGConfig,
        W: np.ndarray,
        E: np.ndarray,
        ages: np.ndarray,
        *,
        t: int = 0,
        insertions: int = 0,
        deletions: int = 0,
    ) -> EquilibriumGNG:
        """A network in a given state (a loaded file, a test's hand-made graph)."""
        W = np.asarray(W, dtype=np.float64)
        E = np.asarray(E, dtype=np.float64)
        ages = np.asarray(ages, dtype=np.int64)
        n = W.shape[0] if W.ndim else 0
        if W.ndim != 2 or n < 2 or E.shape != (n,) or ages.shape != (n, n):
            raise ConfigError(
                f"inconsistent GNG arrays: W {W.shape}, E {E.shape}, ages {ages.shape}"
            )
        gng = cls(config, W[:2])
        gng.reserve(n)
        net = gng._net
        net.W[:n] = W
        net.WT[:, :n] = W.T
        net.E[:n] = E
        net.ages[:n, :n] = ages
        net.counters[:] = (n, t, insertions, deletions)
        return gng

    # ------------------------------------------------------------------ state
    @property
    def n_units(self) -> int:
        return int(self._net.counters[C_UNITS])

    @property
    def dim(self) -> int:
        return self._net.W.shape[1]

    @property
    def W(self) -> np.ndarray:
        view = self._net.W[: self.n_units]
        view.flags.writeable = False  # a write here would miss the column copy WT
        return view

    @property
    def E(self) -> np.ndarray:
        return self._net.E[: self.n_units]

    @property
    def ages(self) -> np.ndarray:
        n = self.n_units
        return self._net.ages[:n, :n]

    @property
    def t(self) -> int:
        return int(self._net.counters[C_T])

    @property
    def insertions(self) -> int:
        return int(self._net.counters[C_INSERTIONS])

    @property
    def deletions(self) -> int:
        return int(self._net.counters[C_DELETIONS])

    @property
    def capacity(self) -> int:
        return self._net.E.shape[0]

    def reserve(self, units: int) -> None:
        """Make room for ``units`` units (at least), so that compiled code can insert."""
        old = self._net
        cap = old.E.shape[0]
        if units <= cap:
            return
        net = self._allocate(self.dim, max(units, 2 * cap), old.fparams, old.iparams)
        n = self.n_units
        net.W[:n] = old.W[:n]
        net.WT[:, :n] = old.WT[:, :n]
        net.E[:n] = old.E[:n]
        net.ages[:n, :n] = old.ages[:n, :n]
        net.counters[:] = old.counters
        self._net = net

    def arrays(self, inputs: int = 0) -> GNGArrays:
        """The compiled arrays, with room for the units ``inputs`` more inputs can insert (one
        per λ). Valid until the next :meth:`reserve`, :meth:`step` or :meth:`fit`."""
        self.reserve(self.n_units + inputs // self.config.lam + 1)
        return self._net

    def edges(self) -> np.ndarray:
        """(m, 3) int array of (i, j, age) with i < j."""
        ages = self.ages
        i, j = np.nonzero(np.triu(ages >= 0, 1))
        return np.stack([i, j, ages[i, j]], axis=1) if len(i) else np.zeros((0, 3), int)

    def _input(self, x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=np.float64)
        if x.shape != (self.dim,):
            raise ConfigError(f"a GNG input must have shape ({self.dim},), got {x.shape}")
        return x

    def nearest_two(self, x: np.ndarray) -> tuple[int, int]:
        """The nearest and second-nearest units (lower index first among equals)."""
        q1, q2 = nearest_two(self._net, self._input(x))
        return int(q1), int(q2)

    # ------------------------------------------------------------------ learning
    def step(self, x: np.ndarray) -> None:
        """Adapt to one input (float64, millimetres)."""
        gng_step(self.arrays(1), self._input(x))

    def fit(self, xs: np.ndarray) -> None:
        """Adapt to the rows of ``xs`` (m, D) in order, in one compiled call; the same result
        as :meth:`step` on each row."""
        xs = np.ascontiguousarray(xs, dtype=np.float64)
        if xs.ndim != 2 or xs.shape[1] != self.dim:
            raise ConfigError(f"GNG inputs must have shape (m, {self.dim}), got {xs.shape}")
        gng_run(self.arrays(len(xs)), xs)

    def quantization_error(self, xs: np.ndarray) -> dict[str, float]:
        """Mean squared distance (mm²) of inputs to their nearest unit, and its RMS per beam."""
        xs = np.asarray(xs, dtype=np.float64)
        W = self.W
        sqn = np.einsum("ij,ij->i", W, W)
        d = sqn[None, :] - 2.0 * xs @ W.T + np.einsum("ij,ij->i", xs, xs)[:, None]
        mse = float(np.maximum(d.min(axis=1), 0.0).mean())
        return {"mse_mm2": mse, "rms_per_beam_mm": math.sqrt(mse / self.dim)}

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path, *, seed: int | None = None, meta: dict | None = None) -> Path:
        """Write the network and what made it to one ``.npz`` file, atomically: a unique
        temporary file then a rename, so that processes sharing a cache never read (or
        truncate) each other's half-written file."""
        path = Path(path)
        if seed is not None:
            check_int("seed", seed, lo=0)
        if meta is not None and not isinstance(meta, dict):
            raise ConfigError(f"meta={shown(meta)} is not allowed; use a dict (JSON) or None")
        # Any: np.savez's stub would read a key of **arrays as its allow_pickle flag.
        arrays: dict[str, Any] = {
            "format": np.array(FORMAT),
            "format_version": np.array(FORMAT_VERSION),
            "prototypes": self.W,
            "errors": self.E,
            "edges": self.edges(),
            "config": np.array(self.config.to_json()),
            "seed": np.array(-1 if seed is None else int(seed)),
            "steps": np.array(self.t),
            "counters": np.array([self.insertions, self.deletions]),
            "meta": np.array(json.dumps(meta or {}, sort_keys=True)),
        }

        def write(tmp: Path) -> None:
            with tmp.open("wb") as fh:  # a file object: np.savez appends no ".npz" to it
                np.savez(fh, **arrays)

        write_with(path, write)
        return path


@dataclass(frozen=True)
class GNGFile:
    """A loaded GNG file: the network plus its seed and the metadata of its training."""

    gng: EquilibriumGNG
    seed: int | None
    meta: dict


_REQUIRED = ("format", "format_version", "prototypes", "errors", "edges", "config", "seed", "meta")
# A file this soda_bench writes has tens to a few thousand units; the (n, n) edge-age matrix
# of more than this would take gigabytes, so such a file is refused as damaged.
MAX_UNITS = 20_000
_MAX_COUNTER = 2**62  # inputs, insertions, edge ages: int64 in the compiled code, with room


def load_gng(path: str | Path, *, beams: int | None = NUM_BEAMS) -> GNGFile:
    """Load a file written by :meth:`EquilibriumGNG.save`; every array is checked (keys,
    shapes, dtypes, finite values, edges, config), so a damaged or foreign file raises
    :class:`~soda_bench.errors.StoreError` naming the file and what is wrong.

    ``beams``: the scan length the prototypes must have, the sensor's by default (``None``:
    any, for networks of other inputs).
    """
    path = Path(path)
    _check_beams(beams)
    if path.is_dir():
        raise StoreError(path, "is a directory, not a GNG file")
    if not path.is_file():
        raise StoreError(path, "GNG file does not exist (train one with `soda-bench gng train`)")
    try:
        with path.open("rb") as fh:
            return _read_gng(fh, path, beams)
    except OSError as err:
        raise StoreError(path, f"cannot be read ({err.strerror or err})") from None


def load_gng_bytes(data: bytes, *, source: str | Path, beams: int | None = NUM_BEAMS) -> GNGFile:
    """:func:`load_gng` of a file's bytes (e.g. a results store's copy); errors name ``source``."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise StoreError(source, f"not a GNG file (a {type(data).__name__}, not bytes)")
    _check_beams(beams)
    return _read_gng(io.BytesIO(bytes(data)), Path(source), beams)


def _read_gng(fh: Any, path: Path, beams: int | None) -> GNGFile:
    def bad(problem: str) -> StoreError:
        return StoreError(path, f"{problem}; retrain it (soda-bench gng train) or remove it")

    try:
        data = np.load(fh, allow_pickle=False)
    except Exception as err:  # numpy raises many kinds for bytes that are no archive
        raise bad(f"not a GNG file (not a readable .npz archive: {err})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise bad("not a GNG file (a single .npy array, not an .npz archive)")
    with data:
        try:
            arrays = {k: data[k] for k in data.files if k in (*_REQUIRED, "steps", "counters")}
        except Exception as err:  # a damaged member: bad CRC, truncated, pickled objects
            raise bad(f"not a readable GNG file (a damaged .npz archive: {err})") from None
        if "format" not in arrays or _text(arrays["format"]) != FORMAT:
            raise StoreError(
                path,
                f"not a soda_bench GNG file (format tag missing or wrong; expected {FORMAT!r}, "
                f"keys present: {sorted(data.files)})",
            )
    missing = [k for k in _REQUIRED if k not in arrays]
    if missing:
        raise bad(f"not a soda_bench GNG file: missing {', '.join(map(repr, missing))}")
    version = _integer(arrays["format_version"])
    if version != FORMAT_VERSION:
        raise StoreError(
            path,
            f"GNG file format version {_shown(arrays['format_version'])}; this soda_bench reads "
            f"{FORMAT_VERSION} (retrain it with this version's `soda-bench gng train`)",
        )
    W = arrays["prototypes"]
    if W.dtype.kind not in "fiu" or W.ndim != 2:
        raise bad(f"prototypes must be a 2-D array of numbers, got {W.dtype} {W.shape}")
    n, dim = W.shape
    if not 2 <= n <= MAX_UNITS or dim < 1:
        raise bad(f"prototypes have shape {W.shape}; a network has 2 to {MAX_UNITS} units")
    W = W.astype(np.float64)
    if not np.isfinite(W).all():
        raise bad(f"prototypes hold {int((~np.isfinite(W)).sum())} NaN or infinite values")
    if beams is not None and dim != beams:
        raise bad(f"prototypes have {dim} beams, the sensor has {beams}")
    E = arrays["errors"]
    if E.dtype.kind not in "fiu" or E.shape != (n,):
        raise bad(f"errors have shape {E.shape} ({E.dtype}), expected ({n},) numbers")
    E = E.astype(np.float64)
    if not (np.isfinite(E).all() and (E >= 0).all()):
        raise bad("errors must be finite and >= 0")
    edges = arrays["edges"]
    if edges.dtype.kind not in "iu" or edges.ndim != 2 or edges.shape[1] != 3:
        raise bad(f"edges must be (m, 3) integer rows (i, j, age), got {edges.dtype} {edges.shape}")
    edges = edges.astype(np.int64)
    if len(edges):
        i, j, age = edges.T
        if i.min() < 0 or j.min() < 0 or max(i.max(), j.max()) >= n or (i == j).any():
            raise bad(f"edges must join two different units of 0..{n - 1}")
        if age.min() < 0 or age.max() > _MAX_COUNTER:
            raise bad(f"edge ages must be integers from 0 to {_MAX_COUNTER}")
    try:
        # Not a text array (None) fails as JSON does: TypeError, a ConfigError from from_json.
        config = GNGConfig.from_json(cast(str, _text(arrays["config"])))
    except ConfigError as err:
        raise bad(f"bad GNG config: {err}") from None
    try:
        meta = json.loads(cast(str, _text(arrays["meta"])))  # None: TypeError, caught
    except (TypeError, ValueError) as err:
        raise bad(f"bad metadata (not JSON: {err})") from None
    if not isinstance(meta, dict):
        raise bad("bad metadata (not a JSON object)")
    seed = _integer(arrays["seed"])
    if seed is None or seed < -1:
        raise bad(f"seed must be an integer >= 0 (or -1: none), got {_shown(arrays['seed'])}")
    steps = _integer(arrays.get("steps", np.array(0)))
    if steps is None or not 0 <= steps <= _MAX_COUNTER:
        raise bad(f"steps must be an integer >= 0, got {_shown(arrays['steps'])}")
    counters = arrays.get("counters", np.zeros(2, dtype=np.int64))
    if (
        counters.dtype.kind not in "iu"
        or counters.shape != (2,)
        or (counters < 0).any()
        or (counters > _MAX_COUNTER).any()
    ):
        raise bad(
            f"counters must be 2 integers >= 0 (insertions, deletions), got {_shown(counters)}"
        )
    ages = np.full((n, n), -1, dtype=np.int64)
    for a, b, age in edges.tolist():
        ages[a, b] = ages[b, a] = age
    gng = EquilibriumGNG.from_arrays(
        config,
        W,
        E,
        ages,
        t=steps,
        insertions=int(counters[0]),
        deletions=int(counters[1]),
    )
    return GNGFile(gng=gng, seed=None if seed < 0 else seed, meta=meta)


def _check_beams(beams: int | None) -> None:
    if beams is not None:
        check_int("beams", beams, lo=1)


def _shown(a: np.ndarray) -> str:
    """A stored value as a message shows it: its value, or its dtype and shape if large."""
    return repr(a.tolist()) if a.size <= 4 else f"a {a.dtype} array of shape {a.shape}"


def _text(a: np.ndarray) -> str | None:
    """A 0-d string array's text (None for anything else)."""
    return str(a[()]) if a.dtype.kind == "U" and a.ndim == 0 else None


def _integer(a: np.ndarray) -> int | None:
    """A 0-d integer array's value (None for anything else)."""
    return int(a[()]) if a.dtype.kind in "iu" and a.ndim == 0 else None
