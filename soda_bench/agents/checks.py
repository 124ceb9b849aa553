"""The value checks the configs share: one wording for every "name=value is not allowed".

Bools are refused as numbers (``True`` is an int to Python, never a count or a rate here),
floats as integers (``10.0`` episodes is a typo or a unit mix-up), and NaN and infinities as
numbers; numpy scalars are accepted and returned as plain Python numbers, so that configs hash
and serialise one spelling of each value.
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path
from typing import Any, cast

import numpy as np

from ..envs.layouts import Layout
from ..envs.loading import load_layout
from ..errors import ConfigError

MAX_COUNT = 2**31 - 1  # step caps, counts, seeds: far beyond any run, within every int32
SHOWN_CHARS = 100  # a value longer than this is cut short in a message


def shown(value: Any) -> str:
    """``repr(value)`` for a one-line message: an array by its shape, whitespace collapsed
    (numpy's repr spans lines), and cut short past ``SHOWN_CHARS``."""
    if isinstance(value, np.ndarray) and value.ndim > 0:
        return f"<{value.dtype} array of shape {value.shape}>"
    try:
        text = " ".join(repr(value).split())
    except Exception:  # a repr that raises must not hide the error being reported
        text = f"<{type(value).__name__}>"
    return text if len(text) <= SHOWN_CHARS else text[: SHOWN_CHARS - 3] + "..."


def check_int(name: str, value: Any, *, lo: int, hi: int = MAX_COUNT, what: str = "") -> int:
    """``value`` as an int in [lo, hi], or a ConfigError naming ``name``; ``what`` explains
    a special value (" (0: none)")."""
    # cast: an Integral compares as an int (the numbers ABCs declare no reflected comparisons).
    if (
        isinstance(value, bool)
        or not isinstance(value, numbers.Integral)
        or not lo <= cast(int, value) <= hi
    ):
        raise ConfigError(
            f"{name}={shown(value)} is not allowed; use an integer from {lo} to {hi}{what}"
        )
    return int(value)


def check_number(
    name: str, value: Any, *, lo: float = -math.inf, hi: float = math.inf, allowed: str
) -> float:
    """``value`` as a finite float in [lo, hi], or a ConfigError naming ``name`` and saying
    what is ``allowed`` ("a number in [0, 1]")."""
    if (
        isinstance(value, bool)
        or not isinstance(value, numbers.Real)
        or not math.isfinite(value)
        or not lo <= cast(float, value) <= hi  # a Real compares as a float (see check_int)
    ):
        raise ConfigError(f"{name}={shown(value)} is not allowed; use {allowed}")
    return float(value)


def check_bool(name: str, value: Any) -> bool:
    """``value`` if it is a bool (numpy's too), else a ConfigError naming ``name``."""
    if not isinstance(value, (bool, np.bool_)):
        raise ConfigError(f"{name}={shown(value)} is not allowed; use True or False")
    return bool(value)


def check_layout(spec: Any, *, name: str = "layout", robot_radius: float = 0.2) -> Layout:
    """The layout ``spec`` names (shipped name, file or layout text), or a ConfigError naming
    it and what is wrong (the layout parser's own message names the file and line)."""
    if isinstance(spec, Layout):
        return spec
    if isinstance(spec, Path):
        spec = str(spec)
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(
            f"{name}={shown(spec)} is not allowed; use a shipped layout name, a layout file or "
            "layout text"
        )
    try:
        return load_layout(spec, robot_radius=robot_radius)
    except UnicodeDecodeError:
        raise ConfigError(
            f"{name}={shown(spec)}: the layout file is not a UTF-8 text file"
        ) from None
    except OSError as err:
        raise ConfigError(
            f"{name}={shown(spec)}: the layout file cannot be read ({err.strerror or err})"
        ) from None
    except (ValueError, TypeError) as err:
        raise ConfigError(f"{name}={shown(spec)} is not allowed: {err}") from None
