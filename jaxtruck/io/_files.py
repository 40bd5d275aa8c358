"""Files written atomically (through a temporary file in the same folder, then renamed: a reader
never sees a half-written file, and an interrupted write leaves the old file or none): npz
without pickle, JSON, text and figures."""

import json
import os
import tempfile
import threading
from pathlib import Path

import numpy as np


WRITING = threading.RLock()
"""Held while a file is written: whoever ends the process early (the command line's Ctrl-C
watcher) waits for it, so no write is cut off half-way."""


def atomic_write(path: str | os.PathLike, write) -> Path:
    """Write through a temporary file in the same folder, then rename: a reader never sees a
    half-written file, and an interrupted write leaves the old file (or none)."""
    path = Path(path)
    with WRITING:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as fh:
                write(fh)
                fh.flush()
                os.fsync(fh.fileno())
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600: give normal permissions
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    return path


def save_npz(path: str | os.PathLike, columns: dict[str, np.ndarray], metadata: dict) -> Path:
    """Write named arrays and a JSON `metadata` entry to an npz file (atomically, no pickle:
    read back with `np.load(path)` and `json.loads(str(f["metadata"]))`)."""
    arrays = {k: np.asarray(v) for k, v in columns.items()}
    if "metadata" in arrays:
        raise ValueError("'metadata' is reserved for the JSON metadata entry")
    arrays["metadata"] = np.asarray(json.dumps(metadata, indent=1, sort_keys=True))
    def write(fh):  # (the arrays' names, which the type checker reads as savez's options)
        np.savez_compressed(fh, **arrays)  # pyright: ignore[reportArgumentType]

    return atomic_write(path, write)


def save_json(path: str | os.PathLike, obj) -> Path:
    """Write `obj` as indented JSON (atomically)."""
    text = json.dumps(obj, indent=1, sort_keys=True, default=float)
    return atomic_write(path, lambda fh: fh.write(text.encode()))


def save_figure(fig, path: str | os.PathLike, **kwargs) -> Path:
    """Save a matplotlib figure atomically (format from the suffix)."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    return atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, **kwargs))


def save_text(path: str | os.PathLike, text: str) -> Path:
    """Write `text` (UTF-8, atomically)."""
    data = text.encode()
    return atomic_write(path, lambda fh: fh.write(data))
