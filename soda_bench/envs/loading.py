"""A layout from any of its sources: a shipped name, a file, layout text, a generated maze's
spec, or a :class:`~.layouts.Layout` (this module sits above :mod:`.layouts` and
:mod:`.generate`, which both stay free of each other's imports)."""

from __future__ import annotations

from pathlib import Path

from ..errors import ConfigError
from .generate import generate, is_spec
from .layouts import (
    LAYOUTS_DIR,
    Layout,
    builtin_layouts,
    check_layout,
    describe,
    looks_like_row,
    parse_layout,
)


def load_layout(spec: str | Path | Layout, *, robot_radius: float = 0.2) -> Layout:
    """A layout from a shipped name, a file path, a layout string, a generated maze's spec
    (``"random:seed=3,size=4x4"``, :mod:`.generate`), or a Layout (checked as a parsed one is,
    returned as is).

    Raises :class:`~soda_bench.errors.ConfigError` naming what is wrong and where.
    """
    if isinstance(spec, Layout):
        check_layout(spec, robot_radius=robot_radius)
        return spec
    if isinstance(spec, Path):
        return _parse_file(spec, robot_radius=robot_radius)
    if not isinstance(spec, str):
        raise ConfigError(
            f"layout={describe(spec)} is not allowed; use a shipped layout name "
            f"({', '.join(builtin_layouts())}), a path to a layout file, a layout string or "
            "a Layout"
        )
    if "\n" in spec or "\r" in spec or spec.strip().startswith("grid:"):
        return parse_layout(spec, robot_radius=robot_radius, source="<string>")
    if is_spec(spec):
        return generate(spec.strip(), robot_radius=robot_radius)
    shipped = LAYOUTS_DIR / f"{spec}.txt"
    if "/" not in spec and _is_file(shipped):
        return _parse_file(shipped, robot_radius=robot_radius)
    if _is_file(Path(spec)):
        return _parse_file(Path(spec), robot_radius=robot_radius)
    if looks_like_row(spec.strip()):  # a one-line grid
        return parse_layout(spec, robot_radius=robot_radius, source="<string>")
    raise ConfigError(
        f"unknown layout {describe(spec)}: not a shipped layout ({', '.join(builtin_layouts())}),"
        " not an existing file, and not a layout string (one with a newline)"
    )


def _is_file(path: Path) -> bool:
    # A string that is a grid or garbage rather than a path (a NUL byte, a name too long for
    # the file system) is simply not a file.
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def _parse_file(path: Path, *, robot_radius: float) -> Layout:
    """Read and parse a layout file; a missing, unreadable or binary file is named."""
    name = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"layout file {name!r} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"layout file {name!r} is a directory, not a layout file") from None
    except (OSError, ValueError) as err:
        reason = getattr(err, "strerror", None) or err
        raise ConfigError(f"layout file {name!r} cannot be read ({reason})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"layout file {name!r} is not a UTF-8 text file (byte {raw[err.start]:#04x} at "
            f"offset {err.start}); a layout is text: header lines, 'grid:' and rows of '.#SG'"
        ) from None
    if "\x00" in text:
        raise ConfigError(
            f"layout file {name!r} holds NUL bytes: it is a binary file, not a layout (header "
            "lines, 'grid:' and rows of '.#SG')"
        )
    return parse_layout(text, robot_radius=robot_radius, source=name)
