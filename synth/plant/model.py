"""Load a plant file into a discrete python-control model and check its published forms.

A plant file may hold several published forms of one model (a transfer function,
a pole/zero table, ARMAX polynomials, a continuous model). ``use`` says which one
the tool designs against; every other form is compared with it and the
disagreements are reported as findings, never silently reconciled.
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

import control as ct
import numpy as np

from ..errors import PlantError
from ..spec.validate import validate_document
from ..spec.yamlio import position_of, read_yaml
from .schema import PlantFile

__all__ = ["Plant", "Finding", "load_plant", "plant_library_dir", "list_plants", "resolve_plant",
           "form_to_discrete"]


@dataclass(frozen=True)
class Finding:
    """One result of a consistency check on a plant's published forms."""

    check: str
    severity: str  # "info", "warning" or "error"
    message: str
    value: float | None = None

    def to_dict(self) -> dict:
        return {"check": self.check, "severity": self.severity, "message": self.message, "value": self.value}


@dataclass(frozen=True)
class Plant:
    """An identified plant ready for design: the discrete model and what is known about it.

    Attributes
    ----------
    name : str
        Library name, e.g. ``ipmc1-position``.
    sys : control.TransferFunction
        Discrete model from voltage (V) to output (``output_unit``) at sample time ``Ts``.
    Ts : float
        Sample time, s.
    band_hz : tuple of float
        Frequency band in which the model was identified, Hz.
    forms : dict
        Every published form as a discrete transfer function, keyed by form name.
    checks : list of Finding
        Consistency findings across the published forms.
    """

    name: str
    description: str
    quantity: str
    input_unit: str
    output_unit: str
    Ts: float
    band_hz: tuple[float, float]
    form_used: str
    use_reason: str
    provenance: str
    notes: tuple[str, ...]
    source: dict
    path: str
    sha256: str
    sys: ct.TransferFunction
    forms: dict = field(default_factory=dict)
    checks: tuple = ()
    interval: tuple | None = None  # (num boxes, den boxes, method) of a continuous interval model

    @property
    def num(self) -> np.ndarray:
        return np.asarray(self.sys.num[0][0], dtype=float)

    @property
    def den(self) -> np.ndarray:
        return np.asarray(self.sys.den[0][0], dtype=float)

    @property
    def dc_gain(self) -> float:
        return float(np.real(ct.dcgain(self.sys)))

    @property
    def has_feedthrough(self) -> bool:
        return len(np.trim_zeros(self.num, "f")) == len(self.den)

    def max_steady_output(self, u_limit: float) -> float:
        """Largest steady output magnitude reachable with |u| <= u_limit (V)."""
        return abs(self.dc_gain) * u_limit


def plant_library_dir() -> Path:
    """Directory of the plant library: ``$SYNTH_PLANTS``, ``./plants`` or the repository's ``plants/``."""
    env = os.environ.get("SYNTH_PLANTS")
    if env:
        return Path(env)
    here = Path.cwd() / "plants"
    if here.is_dir():
        return here
    return Path(__file__).resolve().parents[2] / "plants"


def list_plants(directory: Path | None = None) -> list[str]:
    """Names of all plants in the library, sorted."""
    d = directory or plant_library_dir()
    return sorted(p.stem for p in d.glob("*.yaml"))


def resolve_plant(name: str, directory: Path | None = None) -> Path:
    """Path of library plant ``name``; raises PlantError naming the closest match."""
    import difflib
    d = directory or plant_library_dir()
    if not isinstance(name, str) or not name or "/" in name or "\\" in name or name.startswith("."):
        raise PlantError(f"plant name {name!r} is not a library name (like 'ipmc1-position')")
    p = d / f"{name}.yaml"
    if not p.is_file():
        names = list_plants(d)
        close = difflib.get_close_matches(name, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise PlantError(f"unknown plant {name!r}{hint} (library {d} has: {', '.join(names)})")
    return p


def _display(path: Path) -> str:
    """Path as shown to users and written to certificates: relative to the working directory when inside it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _c2d(num, den, Ts, method) -> ct.TransferFunction:
    return ct.sample_system(ct.tf(num, den), Ts, method=method)


def form_to_discrete(name: str, form, Ts: float, method: str | None) -> ct.TransferFunction:
    """Discrete transfer function of one published form at sample time ``Ts`` (s)."""
    if name == "tf":
        return ct.tf(np.trim_zeros(np.asarray(form.num, float), "f") if any(form.num) else [0.0],
                     form.den, Ts)
    if name == "zpk":
        num = form.gain * np.real(np.poly(form.zeros_c())) if form.zeros else np.array([form.gain])
        den = np.real(np.poly(form.poles_c()))
        return ct.tf(num, den, Ts)
    if name == "armax":
        A, B, nk = list(form.A), list(form.B), form.nk
        n = max(len(A) - 1, len(B) - 1 + nk)
        num = [0.0] * nk + B + [0.0] * (n - nk - (len(B) - 1))
        den = A + [0.0] * (n - (len(A) - 1))
        num = np.trim_zeros(np.asarray(num, float), "f")
        return ct.tf(num, den, Ts)
    if name == "ct_tf":
        return _c2d(np.trim_zeros(np.asarray(form.num, float), "f"), form.den, Ts, method or "zoh")
    if name == "ct_interval_tf":
        num = [0.5 * (lo + hi) for lo, hi in form.num]
        den = [0.5 * (lo + hi) for lo, hi in form.den]
        return _c2d(num, den, Ts, method or "zoh")
    raise PlantError(f"unknown model form {name!r}")


def load_plant(path_or_name: str | Path, directory: Path | None = None) -> Plant:
    """Load a plant by library name or file path.

    Parameters
    ----------
    path_or_name : str or Path
        A library name (``ipmc1-position``) or a path to a plant YAML file.
    directory : Path, optional
        Plant library directory (default :func:`plant_library_dir`).

    Returns
    -------
    Plant

    Raises
    ------
    PlantError
        Malformed file, improper model, or a form that cannot be built.
    """
    from .checks import run_checks

    s = str(path_or_name)
    path = Path(s) if (s.endswith((".yaml", ".yml")) or os.sep in s) else resolve_plant(s, directory)
    spath = _display(path)
    data = read_yaml(path, PlantError)
    pf: PlantFile = validate_document(PlantFile, data, spath, PlantError, what="plant file")
    if path.stem != pf.name:
        raise PlantError(f"plant name {pf.name!r} differs from the file name {path.stem!r}",
                         position_of(data, ("name",), spath))
    method = pf.discretization
    forms: dict[str, ct.TransferFunction] = {}
    for fname in ("tf", "zpk", "armax", "ct_tf", "ct_interval_tf"):
        form = getattr(pf.published, fname)
        if form is None:
            continue
        try:
            G = form_to_discrete(fname, form, pf.sample_time, method)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise PlantError(f"published form {fname!r} cannot be built: {exc}",
                             position_of(data, ("published", fname), spath)) from None
        nn = len(np.trim_zeros(np.asarray(G.num[0][0], float), "f"))
        if nn > len(G.den[0][0]):
            raise PlantError(f"published form {fname!r} is improper (numerator degree above denominator "
                             "degree): a causal discrete model is expected",
                             position_of(data, ("published", fname), spath))
        forms[fname] = G
    G = forms[pf.use]
    raw = path.read_bytes()
    interval = None
    if pf.published.ct_interval_tf is not None:
        interval = (tuple(pf.published.ct_interval_tf.num), tuple(pf.published.ct_interval_tf.den), method or "zoh")
    src = {}
    for fname in forms:
        src[fname] = getattr(pf.published, fname).source
    plant = Plant(
        name=pf.name, description=pf.description, quantity=pf.quantity, input_unit=pf.input_unit,
        output_unit=pf.output_unit, Ts=pf.sample_time, band_hz=tuple(pf.identified_band_hz),
        form_used=pf.use, use_reason=pf.use_reason, provenance=pf.provenance, notes=tuple(pf.notes),
        source=src, path=spath, sha256=hashlib.sha256(raw).hexdigest(), sys=G, forms=forms,
        interval=interval,
    )
    findings = run_checks(plant)
    return _replace(plant, checks=tuple(findings))


def _replace(plant: Plant, **kw) -> Plant:
    from dataclasses import replace
    return replace(plant, **kw)
