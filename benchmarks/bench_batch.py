"""The public PID benchmark batch (benchmarks/batch/): the engine's design against a classical tuning per plant.

    python benchmarks/bench_batch.py [OUT_DIR] [--quick]

Every spec of the batch (written by ``benchmarks/batch/make_batch.py``, one generic spec per
family at the plant's time scale) is compiled by ``synth compile`` in this process (``--jobs``
local processes, locks into ``OUT_DIR/controllers``, never into the repository's). Each spec
names its plant's classical design (SIMC, AMIGO or MIGO, chosen and computed by make_batch.py
without synth) as ``compare_with``, so synth's verifier runs it on the same plant and
scenario; its peak sensitivity, which the certificate's comparison does not carry, is computed
here by the same verifier.

Per plant the judge asks: verdict ``pass``, worst settling no slower than the classical
design's, and Ms no higher than the classical Ms rounded up at the third decimal (the rounding
make_batch.py uses for the spec's ``peak_sensitivity_max``). The physical-limit LP is skipped
(``--no-physical-limit``: it is reported only and never part of a verdict; on the long-delay
plants it alone takes minutes), so the compile time is the design, the exact verification and
the certificate.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BATCH = ROOT / "benchmarks" / "batch"

# one plant per family: the subset `make test` compiles (tests/test_benchmark_batch.py) and `--quick` runs
REPRESENTATIVES = ["fotd-tau0.5", "lags-n3", "spread-a0.2", "nmp-a0.2", "int-lag-t1", "int-delay", "osc-zeta0.5",
                   "unstable-t0.5"]


def _make_batch():
    """benchmarks/batch/make_batch.py as a module (plants and families; it imports no synth)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("make_batch", BATCH / "make_batch.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def ms_rounded(ms: float) -> float:
    """The classical Ms rounded up at the third decimal, as make_batch.py sets ``peak_sensitivity_max``."""
    return math.ceil(ms * 1000.0 - 1e-9) / 1000.0


def _classical(spec: Path) -> dict:
    """The spec's ``compare_with`` design through synth's verifier: Ms, margins, stability, settling."""
    from synth.families import get_family
    from synth.spec.load import load_problem
    from synth.verify.verifier import verify
    problem = load_problem(spec)
    ver = verify(problem, get_family("pid").reference_design(problem, problem.compare_with))
    fr = ver.frequency_dict()
    return {"ms": fr.get("peak_sensitivity"), "pm_deg": fr.get("min_abs_phase_margin_deg"),
            "gm_db": fr.get("gain_margin_db"), "stable": fr.get("stable"), "passed": ver.passed,
            "settling_s": ver.worst("settling_time")}


def _num(x):
    """A certificate number: "inf"/"nan" strings as floats, None stays None."""
    return float(x) if isinstance(x, (int, float, str)) and not isinstance(x, bool) else None


def run(out_dir, jobs: int = 2, stems: list[str] | None = None) -> list[dict]:
    """Compile the batch (``stems``: plant names, default every plant) into ``out_dir``; one row per plant."""
    from synth.cli import main as synth_main
    mb = _make_batch()
    plants = {p["name"]: p for p in mb.PLANTS}
    names = list(plants) if stems is None else list(stems)
    unknown = [n for n in names if n not in plants]
    if unknown:
        raise ValueError(f"not in the batch: {unknown}")
    specs = [BATCH / f"{n}-pid.yaml" for n in names]
    out_dir = Path(out_dir)
    ctl = out_dir / "controllers"
    ctl.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(buf):
        code = synth_main(["compile", *[str(s.relative_to(ROOT)) for s in specs], "--out", str(out_dir),
                           "--controllers", str(ctl), "--jobs", str(jobs), "--json", "--no-report",
                           "--no-physical-limit"])
    wall = time.perf_counter() - t0
    text = buf.getvalue().splitlines()
    start = max((i for i, ln in enumerate(text) if ln == "[" or ln == "[]"), default=None)  # --json: the rows last
    summary = {Path(r["spec"]).stem: r for r in (json.loads("\n".join(text[start:])) if start is not None else [])}
    rows = []
    for name, spec in zip(names, specs):
        p = plants[name]
        stem = spec.stem
        row = {"plant": name, "family": p["family"], "formula": p["formula"], "Ts": p["Ts"], "spec": stem,
               "batch_wall_s": wall, "exit_code": code}
        cls = _classical(spec)
        row["classical_ms"] = cls["ms"]
        row["classical_pm_deg"] = cls["pm_deg"]
        row["classical_gm_db"] = cls["gm_db"]
        row["classical_passes_spec"] = cls["passed"]
        s = summary.get(stem)
        if s is None or "error" in s:
            row.update(verdict="error", error=(s or {}).get("error", "no result"), ahead=False)
            row["classical_settling_s"] = cls["settling_s"]
            rows.append(row)
            continue
        cert = json.loads((out_dir / stem / "controller.json").read_text())
        summ, fr = cert["verification"]["summary"], cert["verification"]["frequency"]
        comp = cert["comparison"]
        pub = next(r for r in comp["table"] if r["metric"] == "settling_time_s_worst")
        row.update(verdict=cert["verdict"], rule=comp["published"]["name"],
                   settling_s=_num(summ["settling_time_s_worst"]), classical_settling_s=_num(pub["published"]),
                   overshoot_pct=_num(summ["overshoot_pct_worst"]), pm_deg=_num(fr["min_abs_phase_margin_deg"]),
                   gm_db=_num(fr.get("gain_margin_db")), ms=_num(fr["peak_sensitivity"]),
                   ms_limit=cert_limit(cert, "peak_sensitivity"), compile_s=_num(cert["timing"]["wall_s"]),
                   solve_s=_num(cert["timing"]["solve_s"]), evaluations=cert["solver"].get("evaluations"),
                   controller={k: cert["controller"][k] for k in ("Kp", "Ki", "Kd", "T", "b")})
        e, c = row["settling_s"], row["classical_settling_s"]
        row["ratio"] = e / c if e is not None and c not in (None, 0) and math.isfinite(e) and math.isfinite(c) else None
        row["ahead"] = bool(row["verdict"] == "pass" and e is not None and c is not None and e <= c
                            and row["ms"] is not None and cls["ms"] is not None
                            and row["ms"] <= ms_rounded(cls["ms"]) + 1e-12)
        rows.append(row)
    return rows


def cert_limit(cert: dict, name: str):
    """The limit of requirement ``name`` in a certificate's loop requirements (None when absent)."""
    for r in cert["verification"]["frequency"].get("requirements", []):
        if r.get("name") == name:
            return _num(r.get("limit"))
    return None


def _f(x, nd=4):
    if x is None:
        return "-"
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return f"{x:.{nd}g}"


def table(rows: list[dict]) -> str:
    """Markdown table, one row per plant, and a closing line counting the plants at or ahead of classical."""
    head = ("| family | plant | Ts (s) | verdict | engine settling (s) | classical settling (s) | engine / classical | "
            "PM (deg) | GM (dB) | Ms engine / classical | compile (s) | at or ahead | classical rule |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    errors = []
    for r in rows:
        if r["verdict"] == "error":
            errors.append(f"{r['plant']}: {r['error']}")
            lines.append(f"| {r['family']} | {r['plant']} ({r['formula']}) | {_f(r['Ts'])} | ERROR ({len(errors)}) | "
                         f"- | {_f(r['classical_settling_s'])} | - | - | - | - / {_f(r['classical_ms'], 5)} | - | NO | - |")
            continue
        lines.append(f"| {r['family']} | {r['plant']} ({r['formula']}) | {_f(r['Ts'])} | {r['verdict']} | "
                     f"{_f(r['settling_s'])} | {_f(r['classical_settling_s'])} | {_f(r['ratio'], 3)} | "
                     f"{_f(r['pm_deg'], 3)} | {_f(r['gm_db'], 3)} | {_f(r['ms'], 5)} / {_f(r['classical_ms'], 5)} | "
                     f"{_f(r['compile_s'], 3)} | {'yes' if r['ahead'] else 'NO'} | {r['rule']} |")
    n_ok = sum(1 for r in rows if r["ahead"])
    ratios = [r["ratio"] for r in rows if r.get("ratio") is not None]
    tail = f"{n_ok} of {len(rows)} plants pass and are at or ahead of their classical tuning"
    if ratios:
        tail += f"; engine / classical settling from {min(ratios):.3g} to {max(ratios):.3g}"
    behind = [r["plant"] for r in rows if not r["ahead"]]
    if behind:
        tail += "; not at or ahead: " + ", ".join(behind)
    notes = "".join(f"\n\n({i}) {e}" for i, e in enumerate(errors, 1))
    return "\n".join(lines) + notes + "\n\n" + tail + "."


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    out = Path(args[0]) if args else ROOT / "build" / "bench" / "batch"
    res = run(out, stems=REPRESENTATIVES if "--quick" in sys.argv else None)
    print(table(res))
