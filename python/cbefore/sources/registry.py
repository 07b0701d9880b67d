"""Format detection and dispatch of :func:`read_log`."""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from pathlib import Path

from cbefore.errors import CbeforeError, LogReadError
from cbefore.sources.base import RotorSpeedLog

__all__ = ["FORMATS", "detect_format", "read_log"]

#: Known formats and their file extensions.
FORMATS: dict[str, tuple[str, ...]] = {
    "tlog": (".tlog", ".mavlink"),
    "ulog": (".ulg", ".ulog"),
    "blackbox": (".bbl", ".bfl", ".bbs"),
    "csv": (".csv",),
    "dataflash": (".bin",),
}

_BLACKBOX_MAGIC = b"H Product:Blackbox"
_ULOG_MAGIC = b"ULog\x01\x12\x35"
_DATAFLASH_MAGIC = b"\xa3\x95\x80"


def detect_format(path: str | os.PathLike[str]) -> str:
    """The format of ``path`` from its magic bytes, else its extension."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            head = fh.read(64)
    except OSError as e:
        raise LogReadError(p, f"cannot read: {e.strerror}") from e
    if not head:
        raise LogReadError(p, "empty file")
    if head.startswith(_ULOG_MAGIC):
        return "ulog"
    if head.startswith(_BLACKBOX_MAGIC):
        return "blackbox"
    if head.startswith(_DATAFLASH_MAGIC):
        return "dataflash"
    if len(head) > 8 and head[8] in (0xFD, 0xFE):
        return "tlog"
    ext = p.suffix.lower()
    for fmt, exts in FORMATS.items():
        if ext in exts:
            return fmt
    if head.lstrip().startswith((b"#", b"t_s")):
        return "csv"
    raise LogReadError(
        p, f"unknown log format (extension `{ext}`); known: {', '.join(FORMATS)} (use fmt=)"
    )


def _reader(fmt: str) -> Callable[[Path], list[RotorSpeedLog]]:
    if fmt == "tlog":
        from cbefore.sources.mavlink import read_tlog

        return read_tlog
    if fmt == "ulog":
        from cbefore.sources.ulog import read_ulog

        return read_ulog
    if fmt == "blackbox":
        from cbefore.sources.blackbox import read_blackbox

        return read_blackbox
    if fmt == "csv":
        from cbefore.sources.csvlog import read_csv

        return read_csv
    if fmt == "dataflash":
        from cbefore.sources.dataflash import read_dataflash

        return read_dataflash
    raise LogReadError("-", f"unknown format `{fmt}`; known: {', '.join(FORMATS)}")


def read_log(
    path: str | os.PathLike[str], fmt: str | None = None, *, decoder: str | None = None
) -> list[RotorSpeedLog]:
    """Reads every log in ``path`` (format from ``fmt``, else magic bytes / extension).

    ``decoder`` chooses the tlog decoder (``"rust"``, the default, or ``"pymavlink"``; see
    :func:`cbefore.sources.mavlink.read_tlog`); only tlogs accept it.

    Raises :class:`LogReadError` (file + problem) for anything that cannot be read; never
    another exception type for bad input.
    """
    p = Path(path)
    if not p.exists():
        raise LogReadError(p, "no such file")
    if p.is_dir():
        raise LogReadError(p, "is a directory")
    if fmt is None:
        fmt = detect_format(p)
    elif fmt not in FORMATS:
        raise LogReadError(p, f"unknown format `{fmt}`; known: {', '.join(FORMATS)}")
    reader = _reader(fmt)
    if decoder is not None:
        if fmt != "tlog":
            raise LogReadError(p, f"decoder= applies to tlogs only, this is a {fmt} file")
        from cbefore.sources.mavlink import DECODERS, read_tlog

        if decoder not in DECODERS:
            raise LogReadError(p, f"unknown tlog decoder `{decoder}`; known: {', '.join(DECODERS)}")
        reader = functools.partial(
            read_tlog, decoder="pymavlink" if decoder == "pymavlink" else "rust"
        )
    try:
        return reader(p)
    except CbeforeError:
        raise
    except MemoryError as e:
        raise LogReadError(p, "out of memory while reading") from e
    except Exception as e:  # a parser library failing on corrupt input
        raise LogReadError(p, f"corrupt or unsupported {fmt} file: {type(e).__name__}: {e}") from e
