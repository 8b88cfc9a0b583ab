"""Safe names and atomic writes for the teaching data (takes, pairs, models).

Rules every store under the data directory follows:

* ids are made by the server (:func:`new_id`) and checked by :func:`check_id` before they
  are joined to a directory: a client string never becomes a path;
* labels are free text kept only inside JSON (:func:`sanitise_label`), never in a file name;
* a file appears whole or not at all (:func:`atomic_write_text`, or the rename of a
  finished temporary).

Example::

    >>> tid = new_id("t")            # 't-20261215-103000-3fa9c1'
    >>> check_id(tid, "t")
    >>> sanitise_label("  walk\\x00 ../x  ")
    'walk ../x'
"""

from __future__ import annotations

import datetime as _dt
import os
import re
import secrets
import tempfile
import unicodedata
from pathlib import Path

#: longest label (characters, after sanitising); a longer one is refused
MAX_LABEL_CHARS = 100
_ID_RE = re.compile(r"^[a-z]{1,3}-\d{8}-\d{6}-[0-9a-f]{6}$")


class LabelError(ValueError):
    """A label or name the server refuses (too long, wrong type)."""


def now_iso() -> str:
    """The current UTC time, ISO 8601, to the second."""
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()


def new_id(prefix: str) -> str:
    """A fresh server-made id: ``<prefix>-YYYYmmdd-HHMMSS-<6 hex>`` (UTC)."""
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%d-%H%M%S")
    return f"{prefix}-{stamp}-{secrets.token_hex(3)}"


def is_id(value: object, prefix: str) -> bool:
    """True if ``value`` is an id this server could have made with ``prefix``."""
    return (isinstance(value, str) and _ID_RE.fullmatch(value) is not None
            and value.startswith(prefix + "-"))


def child(root: Path, name: str) -> Path:
    """``root / name`` after checking that it stays directly inside ``root``."""
    p = (root / name).resolve()
    if p.parent != root.resolve() or name in ("", ".", ".."):
        raise LabelError(f"refusing a path outside {root}")
    return p


def sanitise_label(text: object, max_chars: int = MAX_LABEL_CHARS) -> str:
    """A label safe to store and show: NFC, no control/format characters, single spaces.

    ``../x`` or ``a/b`` stay as text (a label never reaches the filesystem); NUL and other
    control characters are removed; unicode letters and emoji are kept. Raises
    :class:`LabelError` for a non-string or a label longer than ``max_chars`` characters.
    """
    if not isinstance(text, str):
        raise LabelError("a label must be a string")
    s = unicodedata.normalize("NFC", text)
    s = "".join(" " if ch.isspace() else ch for ch in s
                if ch.isspace() or not unicodedata.category(ch).startswith("C"))
    s = " ".join(s.split())
    if len(s) > max_chars:
        raise LabelError(f"label too long: {len(s)} characters (at most {max_chars})")
    return s


def atomic_write_text(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable (best effort)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
