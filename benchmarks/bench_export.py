"""C export against Python: the time of one controller step, per scenario, for one PID, one LQR and one MPC.

Each controller is the committed lock of its ipmc3 spec, exported with ``synth export --lang c`` (double)
into a temporary directory, built with its Makefile and replayed on the re-simulated scenarios
(:func:`synth.export.c.replay_exported`, which also checks the C law against the verified run). The
C step is timed by the export's replay harness (``clock_gettime`` around 64 repetitions per sample for
PID and LQR; for the MPC, whose OSQP workspace is static, 16 runs of the whole trajectory with each step
timed alone). The Python step is what the verified run computes for the same inputs (the scenario's r and
measured y): :func:`synth.sim.sample.controller_step` for PID and LQR (``time.perf_counter`` around each
call), and for the MPC the QP law's own per-sample timing (:class:`synth.families.mpc.MPCController`'s
``stats.times_s``, the figures the verification reports in the build certificate's ``timing``).
Times are per sample in microseconds: median, p99, max over the scenario's samples.

    python benchmarks/bench_export.py
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SPECS = {"pid": "specs/ipmc3-position-pid.yaml", "lqr": "specs/ipmc3-position-lqr.yaml",
         "mpc": "specs/ipmc3-position-mpc.yaml"}


def _stats_us(times_s) -> tuple:
    a = np.asarray(times_s, float) * 1e6
    return float(np.median(a)), float(np.percentile(a, 99)), float(a.max())


def _python_linear(src, r, y) -> list:
    """Per-sample seconds of synth.sim.sample.controller_step along the scenario's r and measured y."""
    from synth.sim.sample import controller_step
    law = src.law
    A, C, aw = law.A, law.C, law.Baw
    B2 = np.column_stack([law.Br, law.By]).reshape(law.n, 2)
    D2 = np.array([law.Dr, law.Dy])
    x = np.zeros(law.n)
    out = []
    for rk, yk in zip(r, y):
        t0 = time.perf_counter()
        _, _, x = controller_step(A, B2, C, D2, aw, x, float(rk), float(yk), law.u_min, law.u_max)
        out.append(time.perf_counter() - t0)
    return out


def _python_mpc(src, r, y) -> tuple:
    """Per-sample seconds of the QP law (its own timing, as in verification) and its QP count."""
    from synth.certificate import design_from_certificate
    runner = design_from_certificate(src.certificate, src.problem).runner
    runner.reset()
    for rk, yk in zip(r, y):
        runner.step(float(rk), float(yk))
    return list(runner.stats.times_s), runner.stats.osqp_calls


def measure() -> list[dict]:
    """One row per controller and scenario: C and Python step times (us), samples, QP samples, replay error."""
    from synth.export.c import _scenario_columns, export_c, replay_exported
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-export-") as d:
        for family, spec in SPECS.items():
            [(src, out)] = export_c([spec], d)
            rep = replay_exported(src, out)
            cols = dict(_scenario_columns(src))
            for sc in rep["scenarios"]:
                c = cols[sc["name"]]
                r, y = np.asarray(c["r"]), np.asarray(c["y"]) + np.asarray(c.get("noise", 0.0))
                if family == "mpc":
                    py, qp = _python_mpc(src, r, y)
                else:
                    py, qp = _python_linear(src, r, y), 0
                ns = sc["step_ns"]
                rows.append({"family": family, "spec": Path(spec).stem, "scenario": sc["name"], "samples": sc["rows"],
                             "qp_samples": qp, "max_abs_du_V": sc["max_abs_du_V"], "replay_passed": rep["passed"],
                             "c_us": (ns["median"] / 1e3, ns["p99"] / 1e3, ns["max"] / 1e3),
                             "python_us": _stats_us(py), "repetitions": sc["repetitions"]})
    return rows


def table(rows: list[dict]) -> str:
    head = ("| controller | scenario | samples | QP samples | C median us | C p99 us | C max us | Python median us | "
            "Python p99 us | Python max us | Python / C (median) | replay max abs du V |")
    out = [head, "|" + "---|" * 12]
    for w in rows:
        c, p = w["c_us"], w["python_us"]
        out.append(f"| {w['spec']} | {w['scenario']} | {w['samples']} | {w['qp_samples']} | {c[0]:.3g} | {c[1]:.3g} | "
                   f"{c[2]:.3g} | {p[0]:.3g} | {p[1]:.3g} | {p[2]:.3g} | {p[0] / c[0]:.0f}x | "
                   f"{w['max_abs_du_V']:.2g}{'' if w['replay_passed'] else ' FAILED'} |")
    return "\n".join(out)


def run() -> str:
    """The Markdown table of C against Python step times (see the module docstring)."""
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        return table(measure())
    finally:
        os.chdir(cwd)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    print(run())
