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

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, NamedTuple

import numba
import numpy as np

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
        for name in ("lam", "age_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"GNG {name}={v!r} is not allowed; use an integer >= 1")
        for name in ("alpha", "beta", "eps_b", "eps_n"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ValueError(f"GNG {name}={v!r} is not allowed; use a number in [0, 1]")
        v = self.error_threshold
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"GNG error_threshold={v!r} is not allowed; use a finite number >= 0")

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> GNGConfig:
        data = json.loads(text)
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown GNG config fields {sorted(unknown)}; known: {sorted(known)}")
        return cls(**data)


PRESETS = {
    "literal": GNGConfig(name="literal"),
    "calibrated": GNGConfig(name="calibrated", error_threshold=CALIBRATED_THRESHOLD),
}


def gng_config(name: str, **overrides: Any) -> GNGConfig:
    """A named configuration (``literal`` or ``calibrated``), optionally with overrides."""
    if name not in PRESETS:
        raise ValueError(f"unknown GNG configuration {name!r}; use one of {sorted(PRESETS)}")
    base = asdict(PRESETS[name])
    unknown = sorted(set(overrides) - set(base))
    if unknown:
        raise ValueError(f"unknown GNG config fields {unknown}; known: {sorted(base)}")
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

_jit = numba.njit(cache=True, nogil=True)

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


@_jit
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


@_jit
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


@_jit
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


@_jit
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
        initial = np.array(initial, dtype=np.float64)
        if initial.ndim != 2 or initial.shape[0] != 2 or not np.isfinite(initial).all():
            raise ValueError(f"initial units must be a finite (2, D) array, got {initial.shape}")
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
        n = W.shape[0]
        if W.ndim != 2 or n < 2 or E.shape != (n,) or ages.shape != (n, n):
            raise ValueError(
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
            raise ValueError(f"a GNG input must have shape ({self.dim},), got {x.shape}")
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
            raise ValueError(f"GNG inputs must have shape (m, {self.dim}), got {xs.shape}")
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
        """Write the network and what made it to one ``.npz`` file."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(
            tmp,
            format=np.array(FORMAT),
            format_version=np.array(FORMAT_VERSION),
            prototypes=self.W,
            errors=self.E,
            edges=self.edges(),
            config=np.array(self.config.to_json()),
            seed=np.array(-1 if seed is None else seed),
            steps=np.array(self.t),
            counters=np.array([self.insertions, self.deletions]),
            meta=np.array(json.dumps(meta or {}, sort_keys=True)),
        )
        tmp.replace(path)  # never leave a half-written file under the real name
        return path


@dataclass(frozen=True)
class GNGFile:
    """A loaded GNG file: the network plus its seed and the metadata of its training."""

    gng: EquilibriumGNG
    seed: int | None
    meta: dict


_REQUIRED = ("format", "format_version", "prototypes", "errors", "edges", "config", "seed", "meta")


def load_gng(path: str | Path) -> GNGFile:
    """Load a file written by :meth:`EquilibriumGNG.save`; ValueError says what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"GNG file {str(path)!r} does not exist")
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as err:
        raise ValueError(f"{path}: not a GNG file (not a readable .npz archive: {err})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: not a GNG file (a single .npy array, not an .npz archive)")
    with data:
        missing = [k for k in _REQUIRED if k not in data.files]
        if "format" not in data.files or str(data["format"]) != FORMAT:
            raise ValueError(
                f"{path}: not a soda_bench GNG file (format tag missing or wrong; "
                f"expected {FORMAT!r}, keys present: {sorted(data.files)})"
            )
        if missing:
            raise ValueError(f"{path}: GNG file is missing {missing}")
        version = int(data["format_version"])
        if version != FORMAT_VERSION:
            raise ValueError(
                f"{path}: GNG file format version {version}; this soda_bench reads {FORMAT_VERSION}"
            )
        W = np.asarray(data["prototypes"], dtype=np.float64)
        E = np.asarray(data["errors"], dtype=np.float64)
        edges = np.asarray(data["edges"])
        if W.ndim != 2 or W.shape[0] < 2 or not np.isfinite(W).all():
            raise ValueError(
                f"{path}: prototypes must be a finite (n >= 2, D) array, got {W.shape}"
            )
        n = W.shape[0]
        if E.shape != (n,):
            raise ValueError(f"{path}: errors have shape {E.shape}, expected ({n},)")
        if edges.ndim != 2 or edges.shape[1] != 3 or (len(edges) and edges[:, :2].max() >= n):
            raise ValueError(f"{path}: edges must be (m, 3) rows (i, j, age) with i, j < {n}")
        try:
            config = GNGConfig.from_json(str(data["config"]))
            meta = json.loads(str(data["meta"]))
        except (ValueError, TypeError) as err:
            raise ValueError(f"{path}: bad GNG config or metadata: {err}") from None
        seed = int(data["seed"])
        ages = np.full((n, n), -1, dtype=np.int64)
        for i, j, age in edges:
            ages[i, j] = ages[j, i] = age
        counters = (int(c) for c in data["counters"]) if "counters" in data.files else (0, 0)
        insertions, deletions = counters
        gng = EquilibriumGNG.from_arrays(
            config,
            W,
            E,
            ages,
            t=int(data["steps"]) if "steps" in data.files else 0,
            insertions=insertions,
            deletions=deletions,
        )
    return GNGFile(gng=gng, seed=None if seed < 0 else seed, meta=meta)
