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
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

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


class EquilibriumGNG:
    """The network: ``prototypes`` (n, D), ``errors`` (n,), symmetric edge ``ages`` (n, n),
    -1 where there is no edge."""

    def __init__(self, config: GNGConfig, initial: np.ndarray) -> None:
        initial = np.array(initial, dtype=np.float64)
        if initial.ndim != 2 or initial.shape[0] != 2 or not np.isfinite(initial).all():
            raise ValueError(f"initial units must be a finite (2, D) array, got {initial.shape}")
        self.config = config
        self.W = initial
        self.E = np.zeros(2)
        self.ages = np.full((2, 2), -1, dtype=np.int64)
        self.sqn = np.einsum("ij,ij->i", self.W, self.W)
        self.t = 0
        self.insertions = 0
        self.deletions = 0

    @property
    def n_units(self) -> int:
        return self.W.shape[0]

    @property
    def dim(self) -> int:
        return self.W.shape[1]

    def edges(self) -> np.ndarray:
        """(m, 3) int array of (i, j, age) with i < j."""
        i, j = np.nonzero(np.triu(self.ages >= 0, 1))
        return np.stack([i, j, self.ages[i, j]], axis=1) if len(i) else np.zeros((0, 3), int)

    def nearest_two(self, x: np.ndarray) -> tuple[int, int]:
        d = self.sqn - 2.0 * (self.W @ x)
        q1 = int(d.argmin())
        d[q1] = np.inf
        return q1, int(d.argmin())

    def step(self, x: np.ndarray) -> None:
        """Adapt to one input (float64, millimetres)."""
        cfg = self.config
        W, ages, sqn = self.W, self.ages, self.sqn
        d = sqn - 2.0 * (W @ x)
        q1 = int(d.argmin())
        d[q1] = np.inf
        q2 = int(d.argmin())
        row = ages[q1]
        mask = row >= 0
        mask[q2] = True
        nbrs = mask.nonzero()[0]  # q1's neighbours, q2 included
        ages_n = row[nbrs] + 1  # age q1's edges ...
        ages_n[nbrs == q2] = 0  # ... and (re)connect q1-q2 with age 0
        row[nbrs] = ages_n
        ages[nbrs, q1] = ages_n
        diff = x - W[q1]
        self.E[q1] += diff @ diff
        wq = W[q1]
        wq += cfg.eps_b * diff
        sqn[q1] = wq @ wq
        wn = W[nbrs]
        wn += cfg.eps_n * (x - wn)
        W[nbrs] = wn
        sqn[nbrs] = np.einsum("ij,ij->i", wn, wn)
        if ages_n.max() > cfg.age_max:
            old = nbrs[ages_n > cfg.age_max]
            ages[q1, old] = -1
            ages[old, q1] = -1
            lonely = [int(j) for j in old if not (ages[j] >= 0).any()]
            if lonely:
                self._delete(sorted(lonely, reverse=True))
        self.t += 1
        if self.t % cfg.lam == 0 and self.E.mean() > cfg.error_threshold:
            self._insert()
        self.E *= 1.0 - cfg.beta

    def _delete(self, units_desc: list[int]) -> None:
        keep = np.setdiff1d(np.arange(self.n_units), units_desc)
        self.W = self.W[keep]
        self.E = self.E[keep]
        self.sqn = self.sqn[keep]
        self.ages = self.ages[np.ix_(keep, keep)]
        self.deletions += len(units_desc)

    def _insert(self) -> None:
        cfg = self.config
        q = int(self.E.argmax())
        nbrs = np.flatnonzero(self.ages[q] >= 0)
        f = int(nbrs[self.E[nbrs].argmax()])
        n = self.n_units
        w_new = 0.5 * (self.W[q] + self.W[f])
        self.W = np.vstack([self.W, w_new])
        self.sqn = np.append(self.sqn, w_new @ w_new)
        ages = np.full((n + 1, n + 1), -1, dtype=np.int64)
        ages[:n, :n] = self.ages
        ages[q, f] = ages[f, q] = -1
        ages[q, n] = ages[n, q] = 0
        ages[f, n] = ages[n, f] = 0
        self.ages = ages
        self.E[q] *= 1.0 - cfg.alpha
        self.E[f] *= 1.0 - cfg.alpha
        self.E = np.append(self.E, self.E[q])
        self.insertions += 1

    def quantization_error(self, xs: np.ndarray) -> dict[str, float]:
        """Mean squared distance (mm²) of inputs to their nearest unit, and its RMS per beam."""
        xs = np.asarray(xs, dtype=np.float64)
        d = self.sqn[None, :] - 2.0 * xs @ self.W.T + np.einsum("ij,ij->i", xs, xs)[:, None]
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
        gng = EquilibriumGNG(config, W[:2])
        gng.W = W
        gng.E = E
        gng.sqn = np.einsum("ij,ij->i", W, W)
        gng.ages = np.full((n, n), -1, dtype=np.int64)
        for i, j, age in edges:
            gng.ages[i, j] = gng.ages[j, i] = age
        gng.t = int(data["steps"]) if "steps" in data.files else 0
        if "counters" in data.files:
            gng.insertions, gng.deletions = (int(c) for c in data["counters"])
    return GNGFile(gng=gng, seed=None if seed < 0 else seed, meta=meta)
