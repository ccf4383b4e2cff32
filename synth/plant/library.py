"""The plant library: find a plant file by name, read and validate it, build its model, check its forms.

``use`` in a plant file says which published form the tool designs against; every other
form is compared with it (:mod:`synth.plant.checks`) and the disagreements are reported as
findings, never silently reconciled.
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import PlantError
from ..project import LIBRARY as _LIBRARY
from ..project import PlantFolder, find_root, plant_folders
from ..strict import validate_document
from ..units import UnitError, parse_quantity
from ..yamlio import position_of, read_yaml
from .checks import run_checks
from .model import Plant, form_to_discrete
from .schema import InputDelay, PlantFile

__all__ = ["load_plant", "plant_library_dir", "list_plants", "plant_index", "resolve_plant", "delayed",
           "with_input_delay"]


def delayed(G, samples: int):
    """G(z) z^-samples: ``samples`` whole samples of dead time at the input."""
    return type(G)(np.asarray(G.num, float), np.concatenate([np.asarray(G.den, float), np.zeros(samples)]), G.Ts)


def with_input_delay(plant: Plant, samples: int) -> Plant:
    """``plant`` with ``samples`` more samples of input dead time (a spec's computation delay).

    Every form of the model, its interval form and ``input_delay_samples`` get the delay, so
    every simulator, the margins, the physical-limit LP and the MPC's prediction see it.
    """
    if not samples:
        return plant
    iv = plant.interval
    return replace(plant, tf=delayed(plant.tf, samples), forms={k: delayed(G, samples) for k, G in plant.forms.items()},
                   interval=None if iv is None else (*iv[:3], iv[3] + samples),
                   input_delay_samples=plant.input_delay_samples + samples)


def _delay_samples(pf, data, spath) -> int:
    """The plant file's ``input_delay`` in whole samples (a located error when it is not one)."""
    import re
    d = pf.input_delay
    if d is None:
        return 0
    loc = position_of(data, ("input_delay",), spath)
    value, rnd = (d.value, d.round) if isinstance(d, InputDelay) else (d, False)
    if isinstance(value, bool):
        raise PlantError("input_delay: expected '<N> samples' or a time such as '0.08 s'", loc)
    if isinstance(value, int):
        n = float(value)
    else:
        m = re.fullmatch(r"\s*([0-9]+)\s*samples?\s*", str(value))
        if m:
            n = float(m.group(1))
        else:
            try:
                n = parse_quantity(value, "s") / pf.sample_time
            except UnitError as exc:
                raise PlantError(f"input_delay: {exc} (expected '<N> samples' or a time such as '0.08 s')", loc) from None
            if abs(n - round(n)) > 1e-9 * max(1.0, abs(n)) and not rnd:
                raise PlantError(f"input_delay {value} is {n:.6g} samples at Ts = {pf.sample_time:g} s, not a whole "
                                 "number: give a multiple of the sample time, or {value: ..., round: true}", loc)
    n = int(round(n))
    if n < 0 or n > 10000:
        raise PlantError(f"input_delay of {n} samples: expected 0 to 10000 samples", loc)
    return n


def _printed_zpk(pf):
    """The published pole/zero table as printed, (zeros, poles, gain), or None when the file has none."""
    z = pf.published.zpk
    if z is None:
        return None
    return tuple(z.zeros_c()), tuple(z.poles_c()), float(z.gain)


LIBRARY = _LIBRARY  # the plant library shipped with synth (synth.project.LIBRARY)


def plant_library_dir() -> Path:
    """Directory of the plant library shipped with synth (package data; this source tree's ``plants/``)."""
    return LIBRARY


def _folders(folders) -> list:
    return list(folders) if folders is not None else plant_folders(find_root())


def plant_index(folders=None) -> dict:
    """Every plant reachable by name: ``{name: (path, origin)}`` in search order (see :mod:`synth.project`).

    Raises
    ------
    PlantError
        Two different files with one plant name (both named); the same file reached twice is one plant.
    """
    index: dict = {}
    for f in _folders(folders):
        for p in sorted(f.path.glob("*.yaml")):
            prev = index.get(p.stem)
            if prev is None:
                index[p.stem] = (p, f.origin)
            elif prev[0].resolve() != p.resolve():
                raise PlantError(f"plant {p.stem!r} is defined twice: {prev[0]} ({prev[1]}) and {p} ({f.origin}); "
                                 "rename one of them")
    return index


def list_plants(folders=None) -> list[str]:
    """Names of every plant reachable by name (the project's, ``$SYNTH_PLANTS``'s and the library's), sorted."""
    return sorted(plant_index(folders))


def resolve_plant(name: str, folders=None) -> Path:
    """Path of the plant named ``name`` in ``folders`` (default: the current directory's project and the library);
    raises PlantError naming the closest match."""
    import difflib
    if not isinstance(name, str) or not name or "/" in name or "\\" in name or name.startswith("."):
        raise PlantError(f"plant name {name!r} is not a library name (like 'ipmc1-position')")
    if folders is not None and isinstance(folders, (str, Path)):
        folders = [PlantFolder(Path(folders).resolve(), "library")]
    fl = _folders(folders)
    index = plant_index(fl)
    if name not in index:
        close = difflib.get_close_matches(name, list(index), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        where = ", ".join(f"{f.path} ({f.origin})" for f in fl)
        raise PlantError(f"unknown plant {name!r}{hint} (searched {where}; they hold: {', '.join(sorted(index))})")
    return index[name][0]


def _display(path: Path) -> str:
    """Path as shown to users and written to certificates.

    A plant of the library shipped with synth is named by its place in the installed package
    (``synth/plants/x.yaml``: the same on every machine, installed or run from this source tree,
    whose ``plants/`` is that package data); any other file relative to the working directory
    when inside it.
    """
    full = path.resolve()
    if full.is_relative_to(LIBRARY.resolve()):
        return (Path("synth") / "plants" / full.relative_to(LIBRARY.resolve())).as_posix()
    base = Path.cwd().resolve()
    if full.is_relative_to(base):
        return full.relative_to(base).as_posix()
    return str(path)


def load_plant(path_or_name: str | Path, directory=None) -> Plant:
    """Load a plant by name or file path.

    Parameters
    ----------
    path_or_name : str or Path
        A plant name (``ipmc1-position``) or a path to a plant YAML file.
    directory : Path or list of PlantFolder, optional
        Where names are looked up: one folder, or the search path of
        :func:`synth.project.plant_folders` (default: the current directory's project, then
        ``$SYNTH_PLANTS``, then the library).

    Returns
    -------
    Plant

    Raises
    ------
    PlantError
        Malformed file, improper model, or a form that cannot be built.
    """
    s = str(path_or_name)
    path = Path(s) if (s.endswith((".yaml", ".yml")) or os.sep in s) else resolve_plant(s, directory)
    spath = _display(path)
    data = read_yaml(path, PlantError)
    pf: PlantFile = validate_document(PlantFile, data, spath, PlantError, what="plant file")
    if path.stem != pf.name:
        raise PlantError(f"plant name {pf.name!r} differs from the file name {path.stem!r}",
                         position_of(data, ("name",), spath))
    method = pf.discretization
    forms: dict = {}
    for fname in ("tf", "zpk", "armax", "ct_tf", "ct_interval_tf"):
        form = getattr(pf.published, fname)
        if form is None:
            continue
        try:
            G = form_to_discrete(fname, form, pf.sample_time, method)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise PlantError(f"published form {fname!r} cannot be built: {exc}",
                             position_of(data, ("published", fname), spath)) from None
        nn = len(np.trim_zeros(np.asarray(G.num, float), "f"))
        if nn > len(G.den):
            raise PlantError(f"published form {fname!r} is improper (numerator degree above denominator "
                             "degree): a causal discrete model is expected",
                             position_of(data, ("published", fname), spath))
        if not np.any(np.asarray(G.num, float) != 0):
            raise PlantError(f"published form {fname!r} has an all-zero numerator: the output would not depend on "
                             "the voltage", position_of(data, ("published", fname), spath))
        forms[fname] = G
    delay = _delay_samples(pf, data, spath)
    if delay:
        forms = {k: delayed(G, delay) for k, G in forms.items()}
    G = forms[pf.use]
    raw = path.read_bytes()
    interval = None
    if pf.published.ct_interval_tf is not None:
        interval = (tuple(pf.published.ct_interval_tf.num), tuple(pf.published.ct_interval_tf.den), method or "zoh",
                    delay)
    src = {}
    for fname in forms:
        src[fname] = getattr(pf.published, fname).source
    plant = Plant(
        name=pf.name, description=pf.description, quantity=pf.quantity, input_unit=pf.input_unit,
        output_unit=pf.output_unit, Ts=pf.sample_time,
        band_hz=tuple(pf.identified_band_hz) if pf.identified_band_hz is not None else None,
        open_loop=pf.open_loop, input_delay_samples=delay, output_unit_assumed=pf.output_unit_assumed,
        form_used=pf.use, use_reason=pf.use_reason, provenance=pf.provenance, notes=tuple(pf.notes),
        source=src, path=spath, sha256=hashlib.sha256(raw).hexdigest(), tf=G, forms=forms,
        interval=interval,
        zpk=_printed_zpk(pf) if pf.use == "zpk" else None, zpk_table=_printed_zpk(pf),
    )
    return replace(plant, checks=tuple(run_checks(plant)))
