"""Write the human-readable outputs of a compiled spec: plots, report.md, report.html, and the index."""
from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import InputError
from .files import write_text_atomic
from .pages import index_html, report_html, report_markdown, requirements_rows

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


def report_from_directory(directory: str | Path) -> Path:
    """Regenerate the report of ``directory`` (build/<spec>) from its controller.json, without re-solving."""
    d = Path(directory)
    f = d / "controller.json"
    if not f.is_file():
        raise InputError(f"{d} has no controller.json: compile the spec first")
    try:
        cert = json.loads(f.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(f"{f}: not valid JSON ({exc})") from None
    write_report(cert, d)
    write_index(d.parent)
    return d / "report.html"


def write_index(build: Path) -> Path:
    """build/index.html over every compiled spec found in ``build``."""
    entries = []
    for f in sorted(Path(build).glob("*/controller.json")):
        try:
            c = json.loads(f.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            continue
        s = c.get("verification", {}).get("summary", {})
        entries.append({"name": f.parent.name, "family": c.get("controller", {}).get("type"),
                        "passed": c.get("passed") or c.get("expected_infeasible_ok"),
                        "settling": s.get("settling_time_s_worst"), "overshoot": s.get("overshoot_pct_worst"),
                        "pm": s.get("phase_margin_deg_worst"), "binding": binding_requirement(c)})
    p = Path(build) / "index.html"
    write_text_atomic(p, index_html(entries))
    return p
