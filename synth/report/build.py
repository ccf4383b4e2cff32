"""Write the human-readable outputs of a compiled spec: plots, report.md, report.html, and the index."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from .files import write_text_atomic
from .pages import index_html, index_markdown, report_html, report_markdown, requirements_rows

__all__ = ["write_report", "write_index", "binding_requirement", "report_from_directory"]


def binding_requirement(cert: dict) -> str | None:
    """The failed requirement, or the passed one with the least relative slack."""
    for d in cert.get("diagnosis", []):
        if d.get("requirement") == "steady_state_reachability":
            return "steady_state_reachability"
    rows = [r for r in requirements_rows(cert) if isinstance(r.get("slack"), (int, float))
            and r["name"] not in ("closed_loop_stable", "zero_steady_state_error", "qp_failures")]
    failed = [r for r in rows if not r["passed"]]
    pool = failed or rows
    if not pool:
        return None

    def rel(r):
        lim = abs(r["limit"]) if r["limit"] else 1.0
        return r["slack"] / lim if math.isfinite(r["slack"]) else math.inf
    r = min(pool, key=rel)
    return f"{r['name']} ({r['where']})"


def write_report(cert: dict, out: Path, plant=None, trajectories: list | None = None,
                 figures: dict | None = None) -> list[str]:
    """Plots and reports for one compiled spec into ``out`` (which holds its CSVs, or pass ``trajectories``,
    or the ``figures`` already drawn as PNG bytes)."""
    from .files import write_bytes_atomic
    if figures is None:  # draw them here (matplotlib is imported only then; a compile's worker drew them)
        from ..plant.library import load_plant
        from .plots import render_plots
        figures = render_plots(cert, plant or load_plant(cert["plant"]), trajectories, out)
    for name, png in figures.items():
        write_bytes_atomic(out / name, png)
    images = list(figures)
    write_text_atomic(out / "report.md", report_markdown(cert, images))
    write_text_atomic(out / "report.html", report_html(cert, images))
    return images


def report_from_directory(directory: str | Path, controllers_dir: str | Path | None = None, index: bool = True) -> Path:
    """Regenerate the report of ``directory`` (build/<spec>) from its controller.json, without re-solving.

    ``index``: also rewrite the index of the build directory (ranking the designs committed in
    ``controllers_dir``, see :func:`write_index`); returns the report's path."""
    d = Path(directory)
    f = d / "controller.json"
    if not f.is_file():
        raise InputError(f"{d} has no controller.json: compile the spec first")
    try:
        cert = json.loads(f.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(f"{f}: not valid JSON ({exc})") from None
    write_report(cert, d)
    if index:
        write_index(d.parent, controllers_dir)
    return d / "report.html"


def write_index(build: Path, controllers_dir: str | Path | None = None, compile_s: dict | None = None,
                executor=None, specs: dict | None = None, log=lambda s: None, scenario_rms: dict | None = None) -> Path:
    """build/index.html and build/index.md over every compiled spec found in ``build``, with each plant's ranking.

    Parameters
    ----------
    build : path
        The build directory (``build/<spec>/controller.json`` per compiled spec).
    controllers_dir : path, optional
        The lock certificates: the specs compiled into ``build`` that have a lock there are ranked per plant
        (:mod:`synth.report.ranking`), their missing or stale yields counted on ``executor`` first. None: no ranking.
    compile_s : dict, optional
        stem -> wall time of its solve in the compile that writes this index, s (absent: shown as "-").
    executor : synth.executor.Executor, optional
        Where the yields' Monte-Carlo chunks run (default: this process).
    specs : dict, optional
        stem -> spec path, for the yields of specs not at the path their lock records.
    log : callable
        Receives one line per yield counted.
    scenario_rms : dict, optional
        stem -> {scenario name: rms applied voltage, V}, measured by the compile that writes this index (the
        scenario CSVs are read for the others).

    Returns
    -------
    Path
        build/index.html.
    """
    build = Path(build)
    entries, compiled = [], {}
    for f in sorted(build.glob("*/controller.json")):
        try:
            c = json.loads(f.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            continue
        compiled[f.parent.name] = c
        s = c.get("verification", {}).get("summary", {})
        entries.append({"name": f.parent.name, "family": c.get("controller", {}).get("type"),
                        "passed": c.get("passed") or c.get("expected_infeasible_ok"),
                        "settling": s.get("settling_time_s_worst"), "overshoot": s.get("overshoot_pct_worst"),
                        "pm": s.get("phase_margin_deg_worst"), "binding": binding_requirement(c)})
    ranking = None
    if controllers_dir is not None and Path(controllers_dir).is_dir():
        ranking = _ranking(build, Path(controllers_dir), compiled, compile_s or {}, executor, specs or {}, log,
                           scenario_rms or {})
    p = build / "index.html"
    write_text_atomic(p, index_html(entries, ranking))
    write_text_atomic(build / "index.md", index_markdown(entries, ranking))
    return p


def _lock_of(controllers_dir: Path, stem: str):
    try:
        c = json.loads((controllers_dir / f"{stem}.json").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return c if isinstance(c, dict) and "verification" in c and "controller" in c else None


def _columns(path: Path, names: tuple) -> dict | None:
    """Columns ``names`` of a scenario CSV as arrays (a split per line: several times faster than loadtxt here)."""
    try:
        lines = path.read_text(encoding="utf-8").split()
    except OSError:
        return None
    head = lines[0].split(",")
    if not all(n in head for n in names):
        return None
    idx = [head.index(n) for n in names]
    rows = [ln.split(",") for ln in lines[1:]]
    return {n: np.array([float(r[i]) for r in rows]) for n, i in zip(names, idx)}


def _own_scenarios(cert: dict) -> list:
    """The spec's own scenarios (not the amplitude checks derived from them)."""
    return [sc for sc in cert["verification"]["scenarios"] if "amplitude" not in sc["metrics"]]


def _ranking(build: Path, ctl: Path, compiled: dict, compile_s: dict, executor, specs: dict, log,
             scenario_rms: dict) -> dict:
    """The ranked tables of the committed designs compiled into ``build`` and their overlays (PNGs in build/ranking/)."""
    from .ranking import YIELD_FILE, plant_groups, update_yields, valid_yields
    locks = {s: c for s in sorted(compiled) if (c := _lock_of(ctl, s)) is not None}
    if not locks:
        return {"groups": [], "left_out": []}
    if (ctl / YIELD_FILE).is_file():  # a project that keeps yields (``synth rank`` started the file): keep it current
        update_yields(ctl, stems=set(locks), executor=executor, specs=specs, log=log)
    # the build holds the committed design only where its controller is the lock's (a failed compile keeps the
    # lock but writes its own design's CSVs)
    same = {s for s in locks if compiled[s].get("controller") == locks[s]["controller"]}
    cache: dict = {}

    def signals(stem: str, scenario: str):
        """t, r, y, u of one scenario of the build (read once)."""
        if (stem, scenario) not in cache:
            sc = next(x for x in locks[stem]["verification"]["scenarios"] if x["name"] == scenario)
            cache[(stem, scenario)] = _columns(build / stem / sc.get("csv", f"{scenario}.csv"), ("t", "r", "y", "u"))
        return cache[(stem, scenario)]

    u_rms = {}
    for stem in sorted(same):
        own = [sc["name"] for sc in _own_scenarios(locks[stem])]
        known = scenario_rms.get(stem) or {}
        if all(n in known for n in own):  # this compile measured them in memory: no CSV to read
            vals = [known[n] for n in own]
        else:
            cols = [signals(stem, n) for n in own]
            vals = None if any(c is None for c in cols) else [float(np.sqrt(np.mean(c["u"] ** 2))) for c in cols]
        if vals:
            u_rms[stem] = max(vals)
    groups, left = plant_groups(locks, valid_yields(ctl), u_rms, {s: compile_s[s] for s in compile_s if s in locks})
    for g in groups:
        g["images"] = _overlays(build, g, locks, same, signals)
    return {"groups": groups, "left_out": left, "yields_kept": (ctl / YIELD_FILE).is_file()}


def _overlays(build: Path, group: dict, locks: dict, same: set, signals) -> list:
    """Bode and step overlays of a plant's designs into build/ranking/; their paths relative to ``build``.

    The step overlay draws the first scenario every design has (the same reference on the same axes), else
    each design's first scenario; designs whose CSVs are not in ``build`` (or not the lock's) are left out of it."""
    from .files import write_bytes_atomic
    from .plots import bode_overlay, step_overlay
    names = [r["name"] for r in group["rows"]]
    if len(names) == 1:  # nothing to overlay: the design's own plots (its report drew them) stand for the overlays
        return [f"{names[0]}/{png}" for png in ("bode.png", "step.png") if (build / names[0] / png).is_file()]
    out = []
    loops = []
    for n in names:
        c = locks[n]
        nominal = next((p for p in c.get("plants", []) if p.get("role") == "nominal"), None)
        if nominal is None:
            continue
        loops.append((f"{n} ({c['controller']['type']})", c["controller"]["num"], c["controller"]["den"],
                      nominal["num"], nominal["den"], c["controller"]["Ts"]))
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in group["plant"])
    plant = _plant(locks[names[0]])
    if loops:
        rel = f"ranking/{safe}-bode.png"
        write_bytes_atomic(build / rel, bode_overlay(loops, None if plant is None else plant.band_hz,
                                                     f"{group['plant']}: loop L = C G of each design"))
        out.append(rel)
    have = [n for n in names if n in same]
    own = {n: [sc["name"] for sc in _own_scenarios(locks[n])] for n in have}
    common = [sc for sc in own[have[0]] if all(sc in own[n] for n in have)] if have else []
    curves = []
    for n in have:
        sc = common[0] if common else own[n][0]
        d = signals(n, sc)
        if d is not None:
            curves.append((n if common else f"{n} ({sc})", d["t"], d["r"], d["y"], d["u"]))
    if curves:
        unit = plant.output_unit if plant is not None else "output unit"
        rel = f"ranking/{safe}-step.png"
        title = f"{group['plant']}: scenario {common[0]}" if common else f"{group['plant']}: each design's first scenario"
        write_bytes_atomic(build / rel, step_overlay(curves, unit, title))
        out.append(rel)
    return out


def _plant(cert: dict):
    """The plant a certificate names, for its unit and band (None when it cannot be found from here)."""
    from ..errors import SynthError
    from ..plant.library import load_plant
    for ref in (cert.get("plant_file"), cert.get("plant")):
        if not ref:
            continue
        try:
            return load_plant(ref)
        except (SynthError, OSError, ValueError):
            continue
    return None
