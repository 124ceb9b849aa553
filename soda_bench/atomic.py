"""Files written whole or not at all: a unique temporary file beside the target, then a rename.

Two processes writing the same artifact (a shared GNG cache, two reports) never see each
other's half-written file, and a kill leaves either the old file or the new one. The
temporary name is unique per writer, so two writers never truncate each other's temp file.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import StoreError

# mkstemp creates its file readable by its owner only; a renamed artifact gets the mode any
# new file would (0o666 less the umask), so that a shared cache stays readable to its users.
# The umask can only be read by setting it: once, at import, before any threads write.
_UMASK = os.umask(0o022)
os.umask(_UMASK)
_MODE = 0o666 & ~_UMASK


@contextmanager
def atomic_path(path: str | Path, *, suffix: str | None = None) -> Iterator[Path]:
    """A temporary path to write ``path``'s new content to; renamed onto ``path`` when the
    block ends without an error, removed otherwise.

    ``suffix`` (default: ``path``'s own) matters to writers that pick a format from the name
    (matplotlib, imageio, numpy's ``.npz``).
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{path.name}.", suffix=path.suffix if suffix is None else suffix,
            dir=path.parent,
        )  # fmt: skip
    except OSError as err:
        raise StoreError(path, f"cannot be written ({err.strerror or err})") from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        os.chmod(tmp_path, _MODE)
        yield tmp_path
        os.replace(tmp_path, path)
    except OSError as err:  # a full disk, a directory made read-only meanwhile
        tmp_path.unlink(missing_ok=True)
        raise StoreError(path, f"cannot be written ({err.strerror or err})") from None
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def write_bytes(path: str | Path, data: bytes) -> None:
    """``path.write_bytes(data)``, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: str | Path, text: str) -> None:
    """``path.write_text(text)`` (UTF-8), atomically."""
    write_bytes(path, text.encode("utf-8"))


def write_with(path: str | Path, writer: Callable[[Path], object]) -> None:
    """``writer(tmp)`` writes the file (e.g. ``fig.savefig``), then it replaces ``path``."""
    with atomic_path(path) as tmp:
        writer(tmp)
