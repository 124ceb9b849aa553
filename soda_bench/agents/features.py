"""SODA's features (eq. 5): normalised inverse-distance activations of the GNG prototypes.

    f_j(y) = ‖y − w_j‖^(−z) / Σ_k ‖y − w_k‖^(−z),   z = 4

An input that equals a prototype exactly gives that unit activation 1 (and the others 0). The
winner, argmax_j f_j = the nearest prototype, is the SMDP state.
"""

from __future__ import annotations

import numpy as np

RESPONSE_EXPONENT = 4.0  # z


class FeatureMap:
    """Frozen prototypes (n, D) in millimetres with fast winner and activation lookups."""

    def __init__(self, prototypes: np.ndarray, *, z: float = RESPONSE_EXPONENT) -> None:
        W = np.array(prototypes, dtype=np.float64)
        if W.ndim != 2 or W.shape[0] < 1 or not np.isfinite(W).all():
            raise ValueError(f"prototypes must be a finite (n, D) array, got shape {W.shape}")
        if not z > 0:
            raise ValueError(f"response exponent z={z!r} is not allowed; use a number > 0")
        self.W = W
        self.z = float(z)
        self._half_z = self.z / 2.0
        self._sqn = np.einsum("ij,ij->i", W, W)

    @property
    def n_units(self) -> int:
        return self.W.shape[0]

    def sq_distances(self, x: np.ndarray) -> np.ndarray:
        """‖x − w_j‖² for every unit (clipped at 0 against rounding)."""
        d = self._sqn - 2.0 * (self.W @ x)
        d += x @ x
        return np.maximum(d, 0.0, out=d)

    def winner(self, x: np.ndarray) -> int:
        return int((self._sqn - 2.0 * (self.W @ x)).argmin())

    def _ratios(self, x: np.ndarray) -> tuple[np.ndarray | None, int]:
        """(d_min / d_j)^(z/2) for every unit, or None on an exact match; and the winner."""
        d = self.sq_distances(x)
        j = int(d.argmin())
        # An exact match computes as 0 or a rounding residue far below any real distance.
        if d[j] <= 1e-12 * (self._sqn[j] + 1.0) and (d[j] == 0.0 or np.array_equal(x, self.W[j])):
            return None, j
        r = np.divide(d[j], d, out=d)  # scaling by d_min keeps d^(-z/2) from underflowing
        if self._half_z == 2.0:
            r *= r
        else:
            r **= self._half_z
        return r, j

    def activations(self, x: np.ndarray) -> np.ndarray:
        """All n normalised activations of input ``x`` (they sum to 1)."""
        r, j = self._ratios(x)
        if r is None:  # an exact match: one-hot
            out = np.zeros(self.n_units)
            out[j] = 1.0
            return out
        return r / r.sum()

    def activation(self, x: np.ndarray, unit: int) -> float:
        """f_unit(x), the quantity hill-climbing climbs."""
        r, j = self._ratios(x)
        if r is None:
            return 1.0 if unit == j else 0.0
        return float(r[unit] / r.sum())
