"""Atomic file output: nothing half-written, nothing good overwritten by something failed."""
from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..jsonio import dumps

__all__ = ["write_text_atomic", "write_bytes_atomic", "write_json_atomic", "staged_directory", "csv_text"]


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same directory and a rename."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o644)  # mkstemp makes 0600 files; outputs are ordinary readable files
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_json_atomic(path: str | Path, obj) -> None:
    """Atomically write ``obj`` as strict, indented JSON (keys in insertion order; see :mod:`synth.jsonio`)."""
    write_text_atomic(path, dumps(obj) + "\n")


def csv_text(columns: dict) -> str:
    """CSV text with a header of the column names and one row per sample (17 significant digits: round-trip)."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], float) for n in names])
    fmt = ",".join(["%.17g"] * len(names))  # one format per row on Python floats: the same text, twice as fast
    lines = [",".join(names)]
    lines += [fmt % tuple(row) for row in data.tolist()]
    return "\n".join(lines) + "\n"


@contextmanager
def staged_directory(final: str | Path):
    """Yield a fresh temporary directory that replaces ``final`` only if the block completes.

    On any exception (including KeyboardInterrupt) the temporary directory is removed
    and ``final`` is left as it was.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent))
    os.chmod(tmp, 0o755)
    try:
        yield tmp
        old = None
        if final.exists():
            old = final.parent / f".{final.name}.old-{os.getpid()}"
            if old.exists():
                shutil.rmtree(old)
            os.replace(final, old)
        os.replace(tmp, final)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
