"""Reading files of a directory that may have been made by anyone: a published directory
(:mod:`.published`) comes from a git clone, a download or a colleague, and a file's matching
SHA-256 only says that it is the file the manifest lists, not that the manifest is honest.

So every read here is of a regular file inside the directory (no symbolic link anywhere on
its path, no FIFO, device or socket: a link to ``/dev/zero`` or a FIFO would grow or hang the
reader for ever), of bounded size, and a gzip stream is inflated only up to what its content
can take (a gzip bomb with a matching hash stops at that bound, in bounded memory).
"""

from __future__ import annotations

import errno
import os
import stat
import zlib
from pathlib import Path, PurePosixPath

from ...errors import StoreError

_KINDS = {
    stat.S_IFIFO: "a FIFO",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFSOCK: "a socket",
    stat.S_IFDIR: "a directory",
}
REGULAR_ONLY = "a published directory holds regular files only"


def _kind(mode: int) -> str:
    return _KINDS.get(stat.S_IFMT(mode), "not a regular file")


def check_relative(directory: Path, rel: object, what: str) -> PurePosixPath:
    """``rel`` as a path inside ``directory``, or a StoreError naming ``what``: not a string, a
    NUL byte, empty, absolute, or with a ``..`` part."""
    if not isinstance(rel, str) or not rel or "\x00" in rel or "\\" in rel:
        raise StoreError(
            directory / "manifest.json",
            f"is damaged: {what} has the path {rel!r}; a path is a relative name like "
            f"'runs/A1-g0-r0.csv.gz'",
        )
    path = PurePosixPath(rel)
    if path.is_absolute() or ".." in path.parts or rel.startswith("~"):
        raise StoreError(
            directory / "manifest.json",
            f"is damaged: {what} has the path {rel!r}, outside the directory",
        )
    return path


def read_inside(directory: Path, rel: str, *, what: str, limit: int) -> bytes:
    """The bytes of the regular file ``directory / rel``, at most ``limit`` of them, or a
    StoreError naming the file: missing, a symbolic link on its way (the file or a folder
    above it inside ``directory``), not a regular file, or larger than ``limit``."""
    parts = check_relative(directory, rel, what).parts
    here = directory
    for part in parts[:-1]:
        here = here / part
        try:
            st = os.lstat(here)
        except FileNotFoundError:
            raise StoreError(
                directory / rel, f"is missing: the manifest lists it ({what})"
            ) from None
        if stat.S_ISLNK(st.st_mode):
            raise StoreError(here, f"is a symbolic link ({what} is under it); {REGULAR_ONLY}")
        if not stat.S_ISDIR(st.st_mode):
            raise StoreError(here, f"is {_kind(st.st_mode)}, not a folder ({what} is under it)")
    f = directory / rel
    try:
        # O_NONBLOCK: opening a FIFO for reading must not wait for a writer; O_NOFOLLOW: a
        # link is refused, not followed.
        fd = os.open(f, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise StoreError(f, f"is missing: the manifest lists it ({what})") from None
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise StoreError(f, f"is a symbolic link ({what}); {REGULAR_ONLY}") from None
        raise StoreError(f, f"cannot be read ({err.strerror or err})") from None
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise StoreError(f, f"is {_kind(st.st_mode)} ({what}); {REGULAR_ONLY}")
        if st.st_size > limit:
            raise StoreError(
                f, f"is {st.st_size:,} bytes, more than the {limit:,} that {what} may take"
            )
        # Its size and one byte more (read(n) allocates n at once): a file that grows while
        # it is read shows, and stops there.
        blob = fh.read(st.st_size + 1)
    if len(blob) > limit:
        raise StoreError(f, f"grew past the {limit:,} bytes that {what} may take while read")
    return blob


def gunzip_bounded(blob: bytes, *, limit: int, name: Path, what: str) -> bytes:
    """``blob``, one gzip stream, inflated: at most ``limit`` bytes of it, in memory of that
    order, or a StoreError naming ``name`` (not gzip, truncated, trailing data, or inflating
    past ``limit``: a gzip bomb)."""
    inflater = zlib.decompressobj(wbits=16 + zlib.MAX_WBITS)
    try:
        out = inflater.decompress(blob, limit + 1)
    except zlib.error as err:
        raise StoreError(name, f"is not a gzip file ({what}: {err})") from None
    if len(out) > limit or inflater.unconsumed_tail:
        raise StoreError(
            name,
            f"inflates past {limit:,} bytes, more than {what} can hold (a gzip bomb, or a file "
            f"that is not the one the manifest describes); nothing more of it was read",
        )
    if not inflater.eof:
        raise StoreError(name, f"is a truncated gzip file ({what})")
    if inflater.unused_data:
        raise StoreError(name, f"has data after its gzip stream ({what})")
    return out
