"""The learner's tie-breaking RNG: a counter-based SplitMix64 stream.

Draw n of a stream is a pure function of (key, n), so the readable Python agent and the
compiled loops (which both call :func:`draw_index`) make exactly the same draws, and a
checkpoint stores the whole generator as two integers.
"""

from __future__ import annotations

import numbers
from typing import Any, cast

import numpy as np

from ..errors import ConfigError
from ..jit import compiled
from .checks import shown

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11, _S53 = (np.uint64(v) for v in (30, 27, 31, 11, 53))
KEY, COUNTER = 0, 1


@compiled()
def draw_index(rng: np.ndarray, n: int) -> int:
    """The next draw of stream ``rng`` (uint64[2]: key, counter) as an index in [0, n)."""
    rng[COUNTER] += np.uint64(1)
    z = rng[KEY] + rng[COUNTER] * _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    z = z ^ (z >> _S31)
    # The top 53 bits as a fraction of 2^53, times n: unbiased to 2^-53 for the n <= 4 here.
    return int(((z >> _S11) * np.uint64(n)) >> _S53)


@compiled()
def draw_unit(rng: np.ndarray) -> float:
    """The next draw of stream ``rng`` as a float in [0, 1) (its top 53 bits)."""
    rng[COUNTER] += np.uint64(1)
    z = rng[KEY] + rng[COUNTER] * _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    z = z ^ (z >> _S31)
    return float(z >> _S11) / 9007199254740992.0  # 2^53


def stream_key(seed: int | list[int] | None) -> int:
    """The key of the stream ``TieRng(seed)``; it never changes as the stream draws, so a
    checkpoint's key says which seed's learner it is."""
    return int(np.random.SeedSequence(seed).generate_state(1, np.uint64)[0])


class TieRng:
    """A tie-breaking stream: ``integers(n)`` like numpy's, state ``(key, counter)``."""

    def __init__(self, seed: int | list[int] | None = None) -> None:
        self.state = np.array([stream_key(seed), 0], dtype=np.uint64)

    def integers(self, n: int) -> int:
        """An index in [0, n), for the small n of ties and actions (n <= 2**10)."""
        return draw_index(self.state, n)

    def random(self) -> float:
        """A float in [0, 1): an exploring learner's coin."""
        return draw_unit(self.state)

    def get_state(self) -> dict[str, int]:
        return {"key": int(self.state[KEY]), "counter": int(self.state[COUNTER])}

    def set_state(self, state: dict[str, int]) -> None:
        self.state[:] = self.checked_state(state)

    @staticmethod
    def checked_state(state: Any) -> tuple[int, int]:
        """(key, counter) of a :meth:`get_state` dict, or a ConfigError saying what is wrong."""
        ok = (
            isinstance(state, dict)
            and set(state) == {"key", "counter"}
            and all(
                # cast: an Integral compares as an int (checks.check_int says why)
                isinstance(v, numbers.Integral)
                and not isinstance(v, bool)
                and 0 <= cast(int, v) < 2**64
                for v in state.values()
            )
        )
        if not ok:
            raise ConfigError(
                f"tie-breaking RNG state {shown(state)} is not allowed: it must be "
                "{'key': int, 'counter': int}, each in [0, 2**64) "
                "(a checkpoint of another soda_bench version?)"
            )
        return int(state["key"]), int(state["counter"])
