"""Markdown and standalone HTML reports of a compiled spec, and the index over all of them."""
from __future__ import annotations

import html
import math
from pathlib import Path

from .ranking import RULE

__all__ = ["requirements_rows", "report_markdown", "report_html", "index_html", "index_markdown", "loop_peaks_text",
           "RANKING_COLUMNS", "ranking_cells"]


def _f(x, nd=4):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, float) and not math.isfinite(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{nd}g}"


def requirements_rows(cert: dict) -> list[dict]:
    """One row per checked requirement: where, name, limit, value, slack, unit, verdict."""
    rows = []
    for sc in cert["verification"]["scenarios"]:
        for r in sc["requirements"]:
            where = sc["name"] + (f" / step {r['step']}" if "step" in r else "")
            rows.append({"where": where, **r})
    for r in cert["verification"]["frequency"]["requirements"]:
        rows.append({"where": "loop", **r})
    return rows


def loop_peaks_text(cert: dict) -> str | None:
    """One sentence on the loop's closed-loop peaks (Mt, balanced disk margin, noise gain), or None when absent."""
    fr = cert["verification"]["frequency"]
    if "complementary_peak" not in fr:
        return None  # a certificate written before they were reported
    lo, hi = fr["disk_margin_gain_db"]
    out = (f"Loop peaks: Mt = max |T| = {_f(fr['complementary_peak'])} at {_f(fr['complementary_peak_hz'])} Hz; "
           f"balanced disk margin alpha = {_f(fr['disk_margin_alpha'])} (phase +/- {_f(fr['disk_margin_deg'])} deg, "
           f"gain {_f(lo, 3)} to {_f(hi, 3)} dB) at {_f(fr['disk_margin_hz'])} Hz; noise gain max |C S| = "
           f"{_f(fr['noise_gain'])} V per output unit at {_f(fr['noise_gain_hz'])} Hz")
    if "unmodelled_dynamics_peak" in fr:
        out += (f"; unmodelled dynamics max |W T| = {_f(fr['unmodelled_dynamics_peak'])} at "
                f"{_f(fr['unmodelled_dynamics_hz'])} Hz (robust stability needs < 1)")
    return out + "."


def _verdict(r):
    if r["passed"]:
        return "pass"
    return f"FAIL (entailed by {r['excused_by']})" if r.get("excused_by") else "FAIL"


def _bound(r):
    return ("<= " if r.get("kind", "max") == "max" else ">= ") + _f(r["limit"])


def _comparison_rows(cert):
    comp = cert.get("comparison")
    if not comp:
        return None, []
    return comp["published"], comp["table"]


TRADEOFF_CURVE = "../tradeoff/{nominal}-peak_sensitivity_max.png"  # where `make tradeoff` draws a finger's curve


def robustness_price_text(cert: dict) -> str | None:
    """One sentence: the worst settling time a robust design gives up against its nominal design (spec ``nominal:``)."""
    pr = cert.get("price_of_robustness")
    if not pr:
        return None
    if "missing" in pr:
        return f"Price of robustness: the nominal design {pr['nominal_spec']} has no lock ({pr['missing']})."
    given = pr.get("settling_time_given_up_s")
    return (f"Price of robustness: worst settling {_f(pr.get('settling_time_s_worst'))} s against "
            f"{_f(pr.get('nominal_settling_time_s_worst'))} s for the nominal design {pr['nominal_spec']}"
            + ("" if pr.get("nominal_passed") else " (which does not pass)")
            + ("." if given is None else f": {_f(given)} s given up." if given >= 0 else
               f": {_f(-given)} s faster, nothing given up."))


def _curve_link(cert: dict) -> str | None:
    pr = cert.get("price_of_robustness")
    return TRADEOFF_CURVE.format(nominal=Path(pr["nominal_spec"]).stem) if pr else None


def report_markdown(cert: dict, images: list[str]) -> str:
    """report.md of a compiled spec."""
    name = Path(cert["spec"]).stem
    lines = [f"# {name}: {'PASS' if cert['passed'] else 'NOT MET'}", "",
             f"Spec `{cert['spec']}` (sha256 `{cert['spec_sha256'][:12]}`), plant `{cert['plant']}` "
             f"(form `{cert['plant_form_used']}`, sha256 `{cert['plant_sha256'][:12]}`), controller "
             f"`{cert['controller']['type']}` by {cert.get('method', '')}.", ""]
    for d in cert.get("diagnosis", []):
        lines.append(f"- **diagnosis:** {d['message']}")
    lines += ["", "## Requirements", "", "| where | requirement | limit | value | slack | unit | verdict |",
              "|---|---|---|---|---|---|---|"]
    for r in requirements_rows(cert):
        lines.append(f"| {r['where']} | {r['name']} | {_bound(r)} | {_f(r['value'])} | {_f(r['slack'])} | "
                     f"{r['unit']} | {_verdict(r)} |")
    if loop_peaks_text(cert):
        lines += ["", loop_peaks_text(cert)]
    lines += ["", "## Settling against the physical limit", "",
              "| scenario | step | settling (s) | shortest possible (s) | multiple |", "|---|---|---|---|---|"]
    for sc in cert["verification"]["scenarios"]:
        for st in sc["metrics"]["steps"]:
            lines.append(f"| {sc['name']} | {_f(st['from'])} -> {_f(st['to'])} | {_f(st.get('settling_time_s'))} | "
                         f"{st.get('settling_limit') or _f(st.get('settling_lower_bound_s'))} | {_f(st.get('settling_multiple'), 3)} |")
    pub, table = _comparison_rows(cert)
    if pub:
        lines += ["", f"## Compared with {pub['name']}", "", f"Source: {pub['source']}.", ""]
        if pub.get("note"):
            lines += [pub["note"], ""]
        lines += ["| metric | this design | published | ratio |", "|---|---|---|---|"]
        for t in table:
            lines.append(f"| {t['metric']} ({t['unit']}) | {_f(t['design'])} | {_f(t['published'])} | {_f(t['ratio'], 3)} |")
        lines.append("")
        lines.append("The published controller " + ("meets every requirement." if pub["passed"] else
                                                     "fails: " + "; ".join(pub["failures"][:6])))
    if robustness_price_text(cert):
        lines += ["", "## Price of robustness", "", robustness_price_text(cert), "",
                  f"Worst settling against Ms for the nominal design, re-solved along Ms (drawn by `make tradeoff`): "
                  f"[{_curve_link(cert)}]({_curve_link(cert)})"]
    lines += ["", "## Plots", ""] + [f"![{i}]({i})" for i in images]
    return "\n".join(lines) + "\n"


_CSS = ("body{font-family:sans-serif;max-width:980px;margin:2em auto;color:#222}"
        "table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:3px 7px}"
        "th{background:#f0f0f0}.pass{color:#176e17}.fail{color:#b00;font-weight:bold}img{max-width:100%}")


def report_html(cert: dict, images: list[str]) -> str:
    """Standalone report.html (images referenced beside it)."""
    e = html.escape
    name = Path(cert["spec"]).stem
    ok = cert["passed"]
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{e(name)}</title><style>{_CSS}</style></head><body>",
             f"<h1>{e(name)}: <span class='{'pass' if ok else 'fail'}'>{'PASS' if ok else 'NOT MET'}</span></h1>",
             f"<p>Spec <code>{e(cert['spec'])}</code>, plant <code>{e(cert['plant'])}</code> "
             f"(form <code>{e(cert['plant_form_used'])}</code>), controller <code>{e(cert['controller']['type'])}</code>.</p>"]
    if cert.get("diagnosis"):
        parts.append("<ul>" + "".join(f"<li><b>diagnosis:</b> {e(d['message'])}</li>" for d in cert["diagnosis"]) + "</ul>")
    parts.append("<h2>Requirements</h2><table id='requirements'><tr><th>where</th><th>requirement</th><th>limit</th>"
                 "<th>value</th><th>slack</th><th>unit</th><th>verdict</th></tr>")
    for r in requirements_rows(cert):
        parts.append(f"<tr><td>{e(r['where'])}</td><td>{e(r['name'])}</td><td>{e(_bound(r))}</td><td>{_f(r['value'])}</td>"
                     f"<td>{_f(r['slack'])}</td><td>{e(r['unit'])}</td>"
                     f"<td class='{'pass' if r['passed'] else 'fail'}'>{_verdict(r)}</td></tr>")
    parts.append("</table>")
    if loop_peaks_text(cert):
        parts.append(f"<p id='loop-peaks'>{e(loop_peaks_text(cert))}</p>")
    parts.append("<h2>Settling against the physical limit</h2><table id='limits'><tr><th>scenario</th><th>step</th>"
                 "<th>settling (s)</th><th>shortest possible (s)</th><th>multiple</th></tr>")
    for sc in cert["verification"]["scenarios"]:
        for st in sc["metrics"]["steps"]:
            parts.append(f"<tr><td>{e(sc['name'])}</td><td>{_f(st['from'])} &rarr; {_f(st['to'])}</td>"
                         f"<td>{_f(st.get('settling_time_s'))}</td><td>{e(st.get('settling_limit') or _f(st.get('settling_lower_bound_s')))}</td>"
                         f"<td>{_f(st.get('settling_multiple'), 3)}</td></tr>")
    parts.append("</table><p>Shortest possible: no input within the voltage limits settles the plant model faster "
                 "(a linear program with bisection on the settling time).</p>")
    pub, table = _comparison_rows(cert)
    if pub:
        parts.append(f"<h2>Compared with {e(pub['name'])}</h2><p>{e(pub['source'])}</p>")
        if pub.get("note"):
            parts.append(f"<p>{e(pub['note'])}</p>")
        parts.append("<table id='comparison'><tr><th>metric</th><th>this design</th><th>published</th><th>ratio</th></tr>")
        for t in table:
            parts.append(f"<tr><td>{e(t['metric'])} ({e(t['unit'])})</td><td>{_f(t['design'])}</td>"
                         f"<td>{_f(t['published'])}</td><td>{_f(t['ratio'], 3)}</td></tr>")
        parts.append("</table><p>The published controller " + ("meets every requirement." if pub["passed"] else
                     "fails: " + e("; ".join(pub["failures"][:6]))) + "</p>")
    if robustness_price_text(cert):
        link = e(_curve_link(cert))
        parts.append(f"<h2>Price of robustness</h2><p id='price-of-robustness'>{e(robustness_price_text(cert))}</p>"
                     f"<p>Worst settling against Ms for the nominal design, re-solved along Ms (drawn by "
                     f"<code>make tradeoff</code>): <a href='{link}'>{link}</a></p>")
    parts.append("<h2>Plots</h2>" + "".join(f"<p><img src='{e(i)}' alt='{e(i)}'></p>" for i in images))
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


RANKING_COLUMNS = ("rank", "design", "family", "verdict", "worst settling (s)", "overshoot (%)", "undershoot (%)",
                   "phase margin (deg)", "Ms", "disk margin alpha", "peak voltage (V)", "rms voltage (V)",
                   "yield 95 % lower bound (gain +/-20 %)", "multiple of the physical limit", "compile time (s)")


def ranking_cells(i: int, row: dict) -> list[str]:
    """The cells of one row of a plant's ranking table (see :data:`RANKING_COLUMNS`), as text; "-" where absent."""
    if row.get("yield_lb") is None:
        y = "-"
    else:
        y = f"{100 * row['yield_lb']:.1f} % ({row['yield_k']}/{row['yield_n']}" + \
            (f", the spec's set {row['yield_set']})" if row.get("yield_set") else ")")
    return [str(i), row["name"], str(row["family"]), str(row["verdict"]), _f(row["settling_s"]),
            _f(row["overshoot_pct"], 3), _f(row["undershoot_pct"], 3), _f(row["pm_deg"], 3), _f(row["ms"], 3),
            _f(row["disk_alpha"], 3), _f(row["u_peak_V"], 3), _f(row["u_rms_V"], 3), y, _f(row["multiple"], 3),
            "-" if row.get("compile_s") is None else f"{row['compile_s']:.1f}"]


def _ranking_intro() -> str:
    return (f"Per plant, its committed designs (the lock certificates), ranked by this rule: {RULE}. The yield is the "
            "fraction of perturbed plants on which the design meets every requirement of its spec: the spec's own "
            "gain +/-20 % set when it has one, else 100 members, seed 0. Voltages: largest over the spec's own "
            "scenarios (rms from the scenario CSVs of this build). Compile time: this compile's solve; - when the "
            "index was written without compiling.")


def _no_yields_text(ranking: dict) -> str | None:
    if ranking.get("yields_kept", True):
        return None
    return ("No yield is counted yet: `synth rank` counts every committed design's (seconds for a PID or an LQR, "
            "minutes for an MPC) into controllers/ranking/gain-20pct.json, and every compile after it keeps that "
            "file current.")


def _left_out_text(left) -> list[str]:
    return [f"{stem} is not ranked: {why}." for stem, why in left]


def index_markdown(entries: list[dict], ranking: dict | None = None) -> str:
    """build/index.md: the compiled specs, then each plant's ranking table, its choice line and overlays."""
    lines = ["# Compiled specs", "", "| spec | family | verdict | worst settling (s) | worst overshoot (%) | "
             "phase margin (deg) | binding requirement |", "|---|---|---|---|---|---|---|"]
    for x in entries:
        lines.append(f"| [{x['name']}]({x['name']}/report.md) | {x['family']} | {'PASS' if x['passed'] else 'NOT MET'} | "
                     f"{_f(x.get('settling'))} | {_f(x.get('overshoot'))} | {_f(x.get('pm'))} | {x.get('binding') or '-'} |")
    if ranking and (ranking["groups"] or ranking["left_out"]):
        lines += ["", "## Which design to put on the rig", "", _ranking_intro(), ""]
        if _no_yields_text(ranking):
            lines += [_no_yields_text(ranking), ""]
        for g in ranking["groups"]:
            lines += [f"### {g['plant']}", "", "| " + " | ".join(RANKING_COLUMNS) + " |",
                      "|" + "---|" * len(RANKING_COLUMNS)]
            for i, r in enumerate(g["rows"], 1):
                cells = ranking_cells(i, r)
                cells[1] = f"[{cells[1]}]({cells[1]}/report.md)"
                lines.append("| " + " | ".join(cells) + " |")
            lines += ["", f"**Rig choice:** {g['choice']}", ""]
            lines += [f"![{im}]({im})" for im in g.get("images", [])]
            lines.append("")
        lines += [f"- {t}" for t in _left_out_text(ranking["left_out"])]
    return "\n".join(lines).rstrip("\n") + "\n"


def _ranking_html(ranking: dict | None) -> str:
    if not ranking or not (ranking["groups"] or ranking["left_out"]):
        return ""
    e = html.escape
    parts = ["<h2 id='ranking'>Which design to put on the rig</h2>", f"<p>{e(_ranking_intro())}</p>"]
    if _no_yields_text(ranking):
        parts.append(f"<p>{e(_no_yields_text(ranking))}</p>")
    for g in ranking["groups"]:
        parts.append(f"<h3>{e(g['plant'])}</h3><table class='ranking' data-plant='{e(g['plant'])}'><tr>"
                     + "".join(f"<th>{e(c)}</th>" for c in RANKING_COLUMNS) + "</tr>")
        for i, r in enumerate(g["rows"], 1):
            cells = [e(c) for c in ranking_cells(i, r)]
            cells[1] = f"<a href='{cells[1]}/report.html'>{cells[1]}</a>"
            verdict = "pass" if r["passed"] else "fail"
            parts.append("<tr>" + "".join(f"<td class='{verdict}'>{c}</td>" if j == 3 else f"<td>{c}</td>"
                                          for j, c in enumerate(cells)) + "</tr>")
        parts.append(f"</table><p class='choice'><b>Rig choice:</b> {e(g['choice'])}</p>")
        parts += [f"<p><img src='{e(im)}' alt='{e(im)}'></p>" for im in g.get("images", [])]
    parts += [f"<p>{e(t)}</p>" for t in _left_out_text(ranking["left_out"])]
    return "".join(parts)


def index_html(entries: list[dict], ranking: dict | None = None) -> str:
    """build/index.html: one row per compiled spec with a link to its report, then each plant's ranking."""
    e = html.escape
    rows = []
    for x in entries:
        rows.append(f"<tr><td><a href='{e(x['name'])}/report.html'>{e(x['name'])}</a></td><td>{e(str(x['family']))}</td>"
                    f"<td class='{'pass' if x['passed'] else 'fail'}'>{'PASS' if x['passed'] else 'NOT MET'}</td>"
                    f"<td>{_f(x.get('settling'))}</td><td>{_f(x.get('overshoot'))}</td><td>{_f(x.get('pm'))}</td>"
                    f"<td>{e(x.get('binding') or '-')}</td></tr>")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>synth: compiled specs</title><style>{_CSS}</style>"
            "</head><body><h1>Compiled specs</h1><table><tr><th>spec</th><th>family</th><th>verdict</th>"
            "<th>worst settling (s)</th><th>worst overshoot (%)</th><th>phase margin (deg)</th><th>binding requirement</th></tr>"
            + "".join(rows) + "</table>" + _ranking_html(ranking) + "</body></html>\n")
