"""SODA's features (eq. 5): normalised inverse-distance activations of the GNG prototypes.

    f_j(y) = ‖y − w_j‖^(−z) / Σ_k ‖y − w_k‖^(−z),   z = 4

An input that equals a prototype exactly gives that unit activation 1 (and the others 0). The
winner, argmax_j f_j = the nearest prototype, is the SMDP state.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..jit import compiled
from ..protocol import MAX_RANGE
from .checks import check_number

RESPONSE_EXPONENT = 4.0  # z


@compiled()
def nearest_within(starts: np.ndarray, count: int, scan: np.ndarray, limit: float) -> int:
    """The row of ``starts[:count]`` (float32 metres) nearest ``scan`` (float32 metres) in
    mean squared distance between their millimetre readings over the beams that both read
    short of the sensor's cap, if that is at most ``limit`` (mm²); -1 if none is. Ties: the
    first row. A2's tolerant recall of its remembered climbs, for the reference and the
    compiled climb alike (one function: the same bits).

    A beam at the cap in either scan is left out: a dropped reading reads the cap (the
    challenge's dropouts), and one dropout several metres from its wall would outweigh every
    other beam (at ``medium`` two readings of one pose are about 790 mm RMS apart over all
    beams, 21 mm over these: docs/agent.md, "A2 under the real-world challenge")."""
    n = scan.shape[0]
    cap = np.float32(MAX_RANGE)
    best, best_d = -1, limit
    for i in range(count):
        d = 0.0
        m = 0
        for j in range(n):
            a, b = starts[i, j], scan[j]
            if a < cap and b < cap:
                e = np.float64(a) * 1000.0 - np.float64(b) * 1000.0
                d += e * e
                m += 1
                if d > best_d * n:  # the mean over m <= n beams is beyond best_d already
                    break
        if m == 0:
            continue
        d /= m
        if d <= best_d and (best < 0 or d < best_d):
            best, best_d = i, d
    return best


@compiled()
def sq_distances(Wt: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """‖x − w_j‖² for every unit j into ``out``; ``Wt`` holds the prototypes as columns (D, n).

    Each unit's sum runs over the beams in order, for all units at once: the inner loop over
    units vectorises with no reordering of any unit's sum, and four beams a pass (still added
    one after the other) cut the loads and stores of ``out`` by four. Every caller (the Python
    agent, the compiled loops) gets the same bits, and an input equal to a prototype exactly 0.
    """
    dim, n = Wt.shape
    for j in range(n):
        out[j] = 0.0
    i = 0
    while i + 4 <= dim:
        x0, x1, x2, x3 = x[i], x[i + 1], x[i + 2], x[i + 3]
        r0, r1, r2, r3 = Wt[i], Wt[i + 1], Wt[i + 2], Wt[i + 3]
        for j in range(n):
            d0 = x0 - r0[j]
            d1 = x1 - r1[j]
            d2 = x2 - r2[j]
            d3 = x3 - r3[j]
            out[j] = (((out[j] + d0 * d0) + d1 * d1) + d2 * d2) + d3 * d3
        i += 4
    while i < dim:
        xi = x[i]
        for j in range(n):
            d = xi - Wt[i, j]
            out[j] += d * d
        i += 1


@compiled()
def argmin(d: np.ndarray) -> int:
    """The first index of the smallest value (numpy's argmin tie rule)."""
    best = 0
    for j in range(1, d.shape[0]):
        if d[j] < d[best]:
            best = j
    return best


@compiled()
def activation_of(d: np.ndarray, unit: int, half_z: float) -> float:
    """f_unit from the squared distances ``d`` (eq. 5): (d_min / d_j)^(z/2) normalised, which
    keeps d^(-z/2) from underflowing; one-hot on an exact match (d_min == 0)."""
    j = argmin(d)
    if d[j] == 0.0:
        return 1.0 if unit == j else 0.0
    total = 0.0
    mine = 0.0
    for k in range(d.shape[0]):
        r = d[j] / d[k]
        r = r * r if half_z == 2.0 else r**half_z
        total += r
        if k == unit:
            mine = r
    return mine / total


class FeatureMap:
    """Frozen prototypes (n, D) in millimetres with fast winner and activation lookups."""

    def __init__(
        self, prototypes: np.ndarray, *, z: float = RESPONSE_EXPONENT, beams: int | None = None
    ) -> None:
        """``beams``, when given, is the scan length the prototypes must have (the sensor's):
        a network of another sensor fails here, not as a numpy broadcast error later."""
        try:
            if np.iscomplexobj(prototypes):
                raise TypeError
            W = np.array(prototypes, dtype=np.float64)
        except (TypeError, ValueError):
            raise ConfigError(
                f"prototypes must be a finite (n, D) array of numbers, got {type(prototypes)}"
            ) from None
        if W.ndim != 2 or W.shape[0] < 1 or W.shape[1] < 1:
            raise ConfigError(f"prototypes must be a finite (n, D) array, got shape {W.shape}")
        if not np.isfinite(W).all():
            raise ConfigError(
                f"prototypes must be a finite (n, D) array: {int((~np.isfinite(W)).sum())} "
                "values are NaN or infinite"
            )
        if beams is not None and W.shape[1] != beams:
            raise ConfigError(f"prototypes have {W.shape[1]} beams, the sensor has {beams}")
        z = check_number("response exponent z", z, lo=0.0, allowed="a finite number > 0")
        if z <= 0:
            raise ConfigError(f"response exponent z={z!r} is not allowed; use a number > 0")
        self.W = W
        self.Wt = np.ascontiguousarray(W.T)  # (D, n): the layout sq_distances reads fastest
        self.z = float(z)
        self.half_z = self.z / 2.0
        self._d = np.empty(W.shape[0])

    @property
    def n_units(self) -> int:
        return self.W.shape[0]

    def sq_distances(self, x: np.ndarray) -> np.ndarray:
        """‖x − w_j‖² for every unit (a new array)."""
        out = np.empty(self.n_units)
        sq_distances(self.Wt, np.asarray(x, dtype=np.float64), out)
        return out

    def winner(self, x: np.ndarray) -> int:
        sq_distances(self.Wt, x, self._d)
        return argmin(self._d)

    def activations(self, x: np.ndarray) -> np.ndarray:
        """All n normalised activations of input ``x`` (they sum to 1)."""
        d = self.sq_distances(x)
        return np.array([activation_of(d, k, self.half_z) for k in range(self.n_units)])

    def activation(self, x: np.ndarray, unit: int) -> float:
        """f_unit(x), the quantity hill-climbing climbs."""
        sq_distances(self.Wt, x, self._d)
        return activation_of(self._d, unit, self.half_z)
