"""The price of a requirement as a curve: re-solve one spec along one requirement or one uncertainty amount.

``synth tradeoff SPEC --vary NAME --from A --to B --points N`` sets the spec's requirement NAME
(its spec field, e.g. ``peak_sensitivity_max``, added for the sweep when the spec lacks it) or
the amount of its uncertainty set NAME (``gain``, ``pole_radius``, ``time_constant``: the
spec's set of that kind, or one of 100 members, seed 0, added when it has none) to N values
from A to B, solves each variant exactly as ``synth compile`` would (the same engine and
verifier; no lock is read or written), and records per point the verdict, the achieved
objective and the one-sided Monte-Carlo lower bound of the yield. Without an uncertainty set
to vary or in the spec, the yield is that of gain +/-20 % (100 members, seed 0). The CSV and
the plot (objective and yield against the varied value, infeasible points marked) go to
``OUT/<spec>-<NAME>.csv`` and ``.png``.

A point whose solve does not meet the spec is reported with its verdict and the best value
reached, never dropped: the curve shows where the requirement stops being achievable.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .requirements import REQUIREMENTS

__all__ = ["TradeoffPoint", "tradeoff", "varied_problem", "VARIABLE_AMOUNTS", "write_tradeoff"]

VARIABLE_AMOUNTS = ("gain", "pole_radius", "time_constant")  # uncertainty sets with an amount
YIELD_SET = {"perturb": "gain", "amount": "20 %", "samples": 100, "seed": 0}  # when the spec has none to report

# a requirement's spec field, its unit as written, and the open domain of its values
# (a flag and a weight are no single number to sweep)
_FIELDS = {r.field: r for r in REQUIREMENTS
           if r.field and r.field not in ("zero_steady_state_error", "unmodelled_dynamics")}
_DOMAIN = {"%": (0.0, 100.0), "": (1.0, math.inf)}  # fractions in (0, 100) %; Ms > 1; everything else > 0


@dataclass
class TradeoffPoint:
    """One point of a curve: the varied value, the verdict, the objective and the yield's lower bound."""

    value: float
    verdict: str
    objective: float
    achieved: float | None  # the design's worst value of the varied requirement (None for an uncertainty amount)
    yield_lower_bound: float | None
    yield_set: str | None
    binding: str | None
    messages: list


def _unit(field: str, problem) -> str:
    u = _FIELDS[field].unit
    return u.replace("output", problem.plant.output_unit)  # "output", "V/output" (noise gain)


def check_variable(name: str, lo: float, hi: float, points: int, problem) -> str:
    """``requirement`` or ``uncertainty`` for a valid sweep; a clear InputError (exit 2) otherwise."""
    if points < 2:
        raise InputError(f"--points {points}: a curve needs at least 2 points")
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo == hi:
        raise InputError(f"--from {lo:g} --to {hi:g}: give two different finite values")
    if name in VARIABLE_AMOUNTS:
        if not (0 <= min(lo, hi) and max(lo, hi) < 100):  # 0: the set left out (the nominal design)
            raise InputError(f"--vary {name}: the amount is a percentage in [0, 100), found {lo:g} to {hi:g}")
        return "uncertainty"
    if name in _FIELDS:
        u = _unit(name, problem)
        a, b = _DOMAIN.get(u, (0.0, math.inf))
        if not (a < min(lo, hi) and max(lo, hi) < b):
            dom = f"({a:g}, {b:g})" if math.isfinite(b) else f"> {a:g}"
            raise InputError(f"--vary {name}: values {lo:g} to {hi:g} {u} leave its domain {dom} {u}".rstrip())
        return "requirement"
    known = sorted(_FIELDS) + list(VARIABLE_AMOUNTS)
    import difflib
    close = difflib.get_close_matches(name, known, n=1)
    raise InputError(f"--vary {name!r} is neither a requirement field nor an uncertainty amount"
                     + (f"; did you mean {close[0]!r}?" if close else "") + f" (one of: {', '.join(known)})")


def varied_problem(path: str | Path, name: str, value: float, kind: str):
    """The spec at ``path`` with ``name`` set to ``value`` (requirement field or uncertainty amount, in its unit)."""
    from .spec.load import build_problem, load_spec
    from .spec.schema import Spec
    from .strict import validate_document
    from .errors import SpecError
    _, data = load_spec(path)
    doc = copy.deepcopy(data)
    if kind == "requirement":
        from .spec.load import load_problem
        unit = _unit(name, load_problem(path))
        doc.setdefault("requirements", {})
        doc["requirements"][name] = f"{value:.12g} {unit}".strip() if unit else float(value)
    else:
        sets = doc.setdefault("uncertainty", [])
        own = [u for u in sets if u.get("perturb") == name]
        if value == 0:  # no uncertainty of this kind: the set is left out
            for u in own:
                sets.remove(u)
            if not sets:
                del doc["uncertainty"]
        elif own:
            own[0]["amount"] = f"{value:.12g} %"
        else:
            sets.append(dict(YIELD_SET, perturb=name, amount=f"{value:.12g} %"))
    spec = validate_document(Spec, doc, str(path), SpecError, what="spec")
    return build_problem(spec, doc, path)


def _yield_of(problem, cert: dict, kind: str | None = None) -> tuple:
    """(lower bound, set label) of the spec's uncertainty set of ``kind`` (else its first), or of gain +/-20 %
    (100 members, seed 0) when it has none."""
    unc = cert["verification"].get("uncertainty") or []
    if unc:
        u = next((u for u in unc if u.get("perturb") == kind), unc[0])
        return float(u["fraction_lower_bound"]), u["name"]
    from .plant.uncertainty import perturbed_plants
    from .spec.schema import UncertaintySet
    from .verify.montecarlo import uncertainty_report, verify_members
    cfg = UncertaintySet(**YIELD_SET)
    members = perturbed_plants(problem.plant, "gain", cfg.samples, cfg.seed, amount=0.2)
    rows = verify_members(problem, {"controller": cert["controller"], "method": cert.get("method", "")}, members)
    rep = uncertainty_report(cfg.label, problem.plant.name, cfg, rows)
    return float(rep["fraction_lower_bound"]), rep["name"]


def _solve_point(task) -> TradeoffPoint:
    """Worker: one point of the curve (pure: reads the spec and plant files, writes nothing)."""
    from .pipeline import solve_problem
    from .report.build import binding_requirement
    path, name, value, kind = task
    problem = varied_problem(path, name, value, kind)
    # as `synth compile` with no lock: the decision carries the objective of the verified design
    out = solve_problem(problem, physical_limit=False, lock=(None, None))
    cert = out.certificate
    obj = out.lock.fresh_objective
    lb, label = _yield_of(problem, cert, name if kind == "uncertainty" else None) if cert.get("controller") \
        else (None, None)
    if kind == "uncertainty" and value == 0:
        lb, label = None, None  # no set at this point: nothing to count
    achieved = None
    if kind == "requirement":
        rows = [r for s_ in cert["verification"]["scenarios"] for r in s_["requirements"]] + \
            cert["verification"]["frequency"]["requirements"]
        vals = [r["value"] for r in rows if r["name"] == _FIELDS[name].name and isinstance(r["value"], (int, float))]
        if vals:
            achieved = float(max(vals) if _FIELDS[name].kind == "max" else min(vals))
    return TradeoffPoint(float(value), cert["verdict"], math.nan if obj is None else float(obj), achieved, lb, label,
                         binding_requirement(cert), list(out.messages))


def tradeoff(spec: str | Path, name: str, lo: float, hi: float, points: int, executor=None) -> list:
    """Solve ``spec`` at ``points`` values of ``name`` from ``lo`` to ``hi`` (see the module docstring).

    Parameters
    ----------
    spec : path
    name : str
        A requirement field (``peak_sensitivity_max``, ``phase_margin_min``, ...; in its unit: %, s,
        deg, dB, Hz, V, or none for Ms) or an uncertainty amount (``gain``, ``pole_radius``,
        ``time_constant``; in %).
    lo, hi : float
    points : int
        At least 2; the values are evenly spaced.
    executor : synth.executor.Executor, optional
        Where the solves run (a local pool or a Dask cluster); default this process.

    Returns
    -------
    list of TradeoffPoint
    """
    from .spec.load import load_problem
    problem = load_problem(spec)
    kind = check_variable(name, float(lo), float(hi), int(points), problem)
    values = np.linspace(float(lo), float(hi), int(points))
    varied_problem(spec, name, float(values[0]), kind)  # a variant that cannot be built fails here, located
    tasks = [(str(spec), name, float(v), kind) for v in values]
    mapper = executor.map if executor is not None else map
    return list(mapper(_solve_point, tasks))


def write_tradeoff(points: list, spec: str | Path, name: str, out_dir: str | Path, unit: str, objective: str) -> tuple:
    """Write ``out_dir/<stem>-<name>.csv`` and ``.png``; returns both paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from .report.files import write_bytes_atomic, write_text_atomic
    stem = Path(spec).stem
    out = Path(out_dir)
    csv = out / f"{stem}-{name}.csv"
    rows = ["value,verdict,objective,achieved,yield_lower_bound,yield_set,binding"]
    for p in points:
        rows.append(f"{p.value:.17g},{p.verdict},{p.objective:.17g},{'' if p.achieved is None else format(p.achieved, '.17g')},"
                    f"{'' if p.yield_lower_bound is None else format(p.yield_lower_bound, '.17g')},"
                    f"{p.yield_set or ''},{(p.binding or '').replace(',', ';')}")
    write_text_atomic(csv, "\n".join(rows) + "\n")
    fig, ax = plt.subplots(figsize=(7, 4))
    x = np.array([p.value for p in points])
    y = np.array([p.objective for p in points], float)
    ok = np.array([p.verdict == "pass" for p in points])
    ax.plot(x, np.where(np.isfinite(y), y, np.nan), "C0-", lw=1)
    ax.plot(x[ok], y[ok], "C0o", label="meets the spec")
    if (~ok).any():
        ax.plot(x[~ok], np.where(np.isfinite(y[~ok]), y[~ok], np.nan), "rx", ms=8, label="not met (best reached)")
    ax.set_xlabel(f"{name} ({unit})" if unit else name)
    ax.set_ylabel("worst settling time (s)" if objective == "fastest_settling" else objective)
    ax.grid(alpha=0.3)
    lb = [p.yield_lower_bound for p in points]
    if any(v is not None for v in lb):
        a2 = ax.twinx()
        a2.plot(x, [np.nan if v is None else 100 * v for v in lb], "C2s--", lw=1, ms=4,
                label=f"yield, 95 % lower bound ({points[0].yield_set})")
        a2.set_ylabel("yield lower bound (%)")
        a2.set_ylim(0, 101)
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = a2.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="best")
    else:
        ax.legend(fontsize=7)
    ax.set_title(f"{stem}: the price of {name}", fontsize=9)
    fig.tight_layout()
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    png = out / f"{stem}-{name}.png"
    write_bytes_atomic(png, buf.getvalue())
    return csv, png
