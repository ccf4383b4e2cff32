"""The project a spec belongs to: its root, its ``[tool.synth]`` settings, and the folders its plants live in.

One rule for everything project-level: the **project root** is the nearest directory at or
above the spec (for a command without a spec: the current directory) that holds a
``pyproject.toml``. ``[tool.synth]`` is read there and nowhere else::

    [tool.synth]
    plants = ["plants", "vendor/models"]   # plant folders, relative to the root (default: plants/ when it exists)
    jobs = 2                               # executor settings (see synth.executor)
    dask = "tcp://host:8786"

A plant named by library name is looked up in the project's folders, then in the folders of
``$SYNTH_PLANTS`` (``os.pathsep``-separated; they add to the search, never hide the library),
then in the plant library shipped with synth. Two different files with one plant name is an
error naming both; the same file reached twice (this repository's ``plants/`` is the library)
is not.
"""
from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .errors import InputError

__all__ = ["find_root", "read_config", "PlantFolder", "plant_folders", "LIBRARY"]


def _library() -> Path:
    """The plant library shipped with synth: package data of an installed wheel, or this source tree's ``plants/``."""
    pkg = Path(__file__).resolve().parent
    for d in (pkg / "plants", pkg.parent / "plants"):
        if d.is_dir():
            return d
    return pkg / "plants"


LIBRARY = _library()


def find_root(start: str | Path | None = None) -> Path | None:
    """The nearest directory at or above ``start`` (a file's directory, or the current directory) holding
    ``pyproject.toml``; None outside any project."""
    p = Path(start if start is not None else ".").resolve()
    if p.is_file():
        p = p.parent
    for d in (p, *p.parents):
        if (d / "pyproject.toml").is_file():
            return d
    return None


def read_config(root: str | Path | None) -> dict:
    """The ``[tool.synth]`` table of ``root/pyproject.toml`` (empty when there is no root or no table)."""
    if root is None:
        return {}
    p = Path(root) / "pyproject.toml"
    if not p.is_file():
        return {}
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: not valid TOML ({exc})") from None
    cfg = data.get("tool", {}).get("synth", {})
    if not isinstance(cfg, dict):
        raise InputError(f"{p}: [tool.synth] must be a table")
    return cfg


@dataclass(frozen=True)
class PlantFolder:
    """A folder plants are looked up in, and where it comes from (``project``, ``SYNTH_PLANTS`` or ``library``)."""

    path: Path
    origin: str


def plant_folders(root: str | Path | None = None) -> list[PlantFolder]:
    """Where library-name plants are looked up, in order: the project's folders, ``$SYNTH_PLANTS``, the library.

    Parameters
    ----------
    root : Path, optional
        Project root (see :func:`find_root`); None: no project folders.

    Raises
    ------
    InputError
        ``[tool.synth] plants`` that is not a list of folder names inside the root, or names a folder that
        does not exist.
    """
    out: list[PlantFolder] = []
    if root is not None:
        root = Path(root).resolve()
        cfg = read_config(root)
        listed = cfg.get("plants")
        where = f"{root / 'pyproject.toml'}: [tool.synth] plants"
        if listed is None:
            if (root / "plants").is_dir():
                out.append(PlantFolder(root / "plants", "project"))
        else:
            if not isinstance(listed, list) or not all(isinstance(x, str) and x for x in listed):
                raise InputError(f"{where} must be a list of folder names, e.g. [\"plants\"]")
            for x in listed:
                d = (root / x).resolve()
                if not d.is_relative_to(root):
                    raise InputError(f"{where}: {x!r} leaves the project root {root}")
                if not d.is_dir():
                    raise InputError(f"{where}: folder {x!r} does not exist under {root}")
                out.append(PlantFolder(d, "project"))
    for x in filter(None, os.environ.get("SYNTH_PLANTS", "").split(os.pathsep)):
        out.append(PlantFolder(Path(x).resolve(), "SYNTH_PLANTS"))
    lib = LIBRARY.resolve()
    out.append(PlantFolder(lib, "library"))
    seen, unique = set(), []
    for f in out:  # one folder reached twice (this repository's plants/ is the library) is searched once
        if f.path not in seen:
            seen.add(f.path)
            unique.append(PlantFolder(f.path, "library") if f.path == lib else f)
    return unique
