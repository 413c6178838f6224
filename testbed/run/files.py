"""Result files written atomically: a reader sees the old file or the whole new one, never a part.

The temporary file is created beside the target with `open(..., 0o666)` semantics, so the final
file gets the mode a plain `open(path, "w")` would give it (0644 under the usual umask 022),
unlike `tempfile.mkstemp`, whose files stay 0600.
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path
from typing import Any

_CREATE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)


def _create_temporary(folder: Path, name: str) -> tuple[int, Path]:
    """A new, empty dot file in `folder` (mode 0o666 less the umask), open for writing."""
    while True:
        tmp = folder / f".{name}.{secrets.token_hex(6)}"
        try:
            return os.open(tmp, _CREATE_FLAGS, 0o666), tmp
        except FileExistsError:  # pragma: no cover - 48 random bits collided
            continue


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write `text` (UTF-8, newlines as given) to `path` atomically; creates the parent folder.

    The text goes to a temporary dot file in the same folder, which is then renamed over `path`;
    on any failure (Ctrl-C included) the temporary file is removed and `path` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _create_temporary(path.parent, path.name)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: str | Path, data: dict[str, Any]) -> Path:
    """Write `data` as indented JSON (NaN and infinity refused: ValueError) to `path` atomically."""
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    return write_text_atomic(path, text)
