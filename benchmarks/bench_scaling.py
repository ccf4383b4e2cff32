"""How the cost of a first compile grows with the problem: input dead time, plant order, scenario length.

    python benchmarks/bench_scaling.py [--table delay|order|length ...] [--delays 5 20 ...]
                                       [--orders 2 4 ...] [--lengths 10 30 ...] [--json FILE]

Every row is one *first* compile, in process: :func:`synth.pipeline.compile_spec` of a spec
written into a temporary directory, its lock directory (``controllers_dir``) an empty
temporary directory, so there is no committed lock and no cached physical-limit bound (the
LP runs every time), and no report files (``report=False``: plots are not what scales).
One warm-up compile before the tables takes the imports and numba's first call out of the
first row.

Tables (a PID, ``fastest_settling``, one step of 1 output unit at 1 s, 2 % band,
overshoot <= 20 %, phase margin >= 45 deg, zero steady-state error, +/-10 V):

* **delay**: 1/(s + 1) at Ts = 20 ms with N samples of input dead time (``input_delay``),
  one 30 s step, settling <= 25 s;
* **order**: 1/(s + 1)^n at Ts = 0.1 s, one 30 s step, settling <= 25 s. The plant file gives
  the model as ``zpk`` (the zoh poles e^-Ts, exactly n-fold, and the zoh zeros computed here
  in state space from the cascade of n first-order lags, not from an expanded polynomial).
  The loader still turns every form into a polynomial pair, and the expanded polynomial of
  an n-fold pole is ill-conditioned (np.roots spreads an n-fold root by about eps^(1/n)
  relative): that limits the order a plant file can carry (n = 16 is refused, see the table);
* **length**: 1/(s + 1) at Ts = 20 ms with 5 samples of dead time, one step, scenario
  duration T, settling <= 0.8 T.

Columns: the parameter, the compile's wall time, the share of it spent in the physical-limit
LP (the certificate's ``timing`` when it records it, otherwise measured here around
:func:`synth.analysis.limits.settling_time_lower_bound`), its bound, and the time per engine
evaluation (the certificate's ``timing.solve_s`` over ``solver.evaluations``). A compile that
fails is a row with its error.

``run()`` returns the Markdown for ``benchmarks/RESULTS.md``.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

DELAYS = (5, 20, 50, 100, 200)
ORDERS = (2, 4, 8, 16)
LENGTHS_S = (10, 30, 100, 300)
TARGET_100_S = 10.0  # the 100-sample-delay plant's first compile, s (issue "A new user's first hour", item 6)

_PYPROJECT = '[project]\nname = "bench-scaling"\nversion = "0"\n'


def _plant_lag(name: str, Ts: float, delay: int) -> str:
    """Plant file of 1/(s + 1) at ``Ts`` (s) with ``delay`` samples of input dead time."""
    return (f"name: {name}\ndescription: first-order lag 1/(s + 1), {delay} samples of input dead time\n"
            "quantity: position\ninput_unit: V\noutput_unit: mm\n"
            f"sample_time: {Ts!r}\n" + (f"input_delay: {delay} samples\n" if delay else "")
            + "discretization: zoh\npublished:\n  ct_tf: {num: [1], den: [1, 1], source: bench}\n"
            "use: ct_tf\nuse_reason: the only form there is\nprovenance: benchmarks/bench_scaling.py\n")


def lag_cascade_zpk(n: int, Ts: float) -> tuple[list, list, float]:
    """zoh discretisation of 1/(s + 1)^n as zeros, poles and gain, computed in state space.

    The cascade of n lags x_i' = -x_i + x_{i-1} (x_0 = u, y = x_n) is discretised by the
    matrix exponential of the augmented matrix; the zeros are the finite transmission zeros of
    the discrete realisation (generalised eigenvalues of its Rosenbrock pencil), the poles
    e^-Ts exactly, n-fold, the gain C B (the first Markov parameter, relative degree one).

    Returns
    -------
    zeros : list of complex
    poles : list of float
    gain : float
        Leading numerator coefficient (output unit per V).
    """
    import scipy.linalg as sla
    A = -np.eye(n) + np.diag(np.ones(n - 1), -1)
    B = np.zeros(n)
    B[0] = 1.0
    C = np.zeros(n)
    C[-1] = 1.0
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A * Ts
    M[:n, n] = B * Ts
    E = sla.expm(M)
    Ad, Bd = E[:n, :n], E[:n, n]
    # Rosenbrock pencil [[Ad - z I, Bd], [C, 0]]: its finite generalised eigenvalues are the zeros
    P = np.block([[Ad, Bd[:, None]], [C[None, :], np.zeros((1, 1))]])
    Q = np.zeros((n + 1, n + 1))
    Q[:n, :n] = np.eye(n)
    ev = sla.eigvals(P, Q)
    zeros = [complex(z) for z in ev if np.isfinite(z)]
    return zeros, [math.exp(-Ts)] * n, float(C @ Bd)


def _plant_order(name: str, n: int, Ts: float) -> str:
    zeros, poles, gain = lag_cascade_zpk(n, Ts)

    def c(z: complex) -> str:
        return f'"{z.real!r}{z.imag:+.17g}j"' if abs(z.imag) > 0 else f'"{z.real!r}"'
    return (f"name: {name}\ndescription: 1/(s + 1)^{n}, zoh at {Ts:g} s\nquantity: position\ninput_unit: V\n"
            f"output_unit: mm\nsample_time: {Ts!r}\npublished:\n  zpk:\n"
            f"    zeros: [{', '.join(c(z) for z in zeros)}]\n    poles: [{', '.join(c(complex(p)) for p in poles)}]\n"
            f"    gain: {gain!r}\n    source: bench\nuse: zpk\nuse_reason: the cascade's zoh in state space\n"
            "provenance: benchmarks/bench_scaling.py\n")


def _spec(plant: str, duration_s: float, settling_s: float) -> str:
    return (f"plant: {plant}\ncontroller: {{family: pid}}\nactuator: {{min: -10 V, max: 10 V}}\n"
            "requirements:\n  overshoot_max: 20 %\n"
            f"  settling_time_max: {settling_s:g} s\n  settling_band: 2 %\n  zero_steady_state_error: true\n"
            "  phase_margin_min: 45 deg\n"
            f"scenarios:\n  - {{name: step, duration: {duration_s:g} s, reference: [{{at: 1 s, value: 1 mm}}]}}\n"
            "objective: fastest_settling\n")


def compile_once(plant_text: str, name: str, duration_s: float = 30.0, settling_s: float = 25.0) -> dict:
    """One first compile (no lock, no cached bound) of a PID spec on the plant ``plant_text``; times in s."""
    import synth.diagnosis as diagnosis
    from synth.pipeline import compile_spec
    lp = {"s": 0.0, "calls": 0}
    inner = diagnosis.settling_time_lower_bound

    def timed(*a, **kw):  # the LP's share, measured where the pipeline calls it
        t = time.perf_counter()
        try:
            return inner(*a, **kw)
        finally:
            lp["s"] += time.perf_counter() - t
            lp["calls"] += 1
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "pyproject.toml").write_text(_PYPROJECT)
        (tmp / "plants").mkdir()
        (tmp / "plants" / f"{name}.yaml").write_text(plant_text)
        spec = tmp / f"{name}-pid.yaml"
        spec.write_text(_spec(name, duration_s, settling_s))
        (tmp / "controllers").mkdir()
        diagnosis.settling_time_lower_bound = timed
        t0 = time.perf_counter()
        try:
            res = compile_spec(spec, tmp / "build", tmp / "controllers", report=False)
        except Exception as exc:  # a plant the loader refuses, an engine failure: a row that says so
            why = str(exc).splitlines()[0].replace(f"{tmp}/", "")
            return {"error": f"{type(exc).__name__}: {why if len(why) <= 150 else why[:150] + ' ...'}",
                    "wall_s": time.perf_counter() - t0}
        finally:
            diagnosis.settling_time_lower_bound = inner
        wall = time.perf_counter() - t0
    cert = res.certificate
    timing = cert.get("timing") or {}
    lp_s = timing.get("physical_limit_s", lp["s"])
    solver = cert.get("solver") or {}
    ev = solver.get("evaluations")
    entries = ((cert.get("verification") or {}).get("physical_limit") or {}).get("entries") or []
    return {"wall_s": wall, "lp_s": lp_s, "lp_calls": lp["calls"], "verdict": cert.get("verdict"),
            "bound_s": entries[0].get("lower_bound_s") if entries else None,
            "solve_s": timing.get("solve_s"), "evaluations": ev,
            "per_evaluation_ms": (1e3 * timing["solve_s"] / ev) if ev and timing.get("solve_s") else None,
            "settling_s": ((cert.get("verification") or {}).get("summary") or {}).get("settling_time_s_worst")}


def delay_table(delays=DELAYS) -> list:
    """First compile against input dead time (samples) of 1/(s + 1) at Ts = 20 ms."""
    return [{"delay_samples": N, **compile_once(_plant_lag(f"lag-d{N}", 0.02, N), f"lag-d{N}")} for N in delays]


def order_table(orders=ORDERS) -> list:
    """First compile against plant order n of 1/(s + 1)^n at Ts = 0.1 s."""
    return [{"order": n, **compile_once(_plant_order(f"lag-n{n}", n, 0.1), f"lag-n{n}")} for n in orders]


def length_table(lengths=LENGTHS_S) -> list:
    """First compile against the scenario's duration (s), 1/(s + 1) at Ts = 20 ms with 5 samples of dead time."""
    return [{"duration_s": T, **compile_once(_plant_lag(f"lag-t{T:g}", 0.02, 5), f"lag-t{T:g}", float(T), 0.8 * T)}
            for T in lengths]


def _f(x, fmt="{:.3g}") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def markdown(tables: dict) -> str:
    """The tables as Markdown (``tables``: name -> rows of :func:`delay_table` and the others)."""
    heads = {"delay": ("delay (samples)", "delay_samples",
                       "1/(s + 1), Ts = 20 ms, input dead time N Ts, one 30 s step"),
             "order": ("order n", "order", "1/(s + 1)^n, Ts = 0.1 s (zpk: n-fold zoh pole), one 30 s step"),
             "length": ("scenario (s)", "duration_s", "1/(s + 1), Ts = 20 ms, 5 samples of dead time, one step of "
                                                      "the given duration, settling <= 0.8 of it")}
    lines = ["## Cost against problem size (first compile: no lock, no cached physical limit)", "",
             "One `compile_spec` in process per row (`benchmarks/bench_scaling.py`; no plots), a PID with "
             "`fastest_settling`, 2 % band, overshoot <= 20 %, PM >= 45 deg, zero steady-state error, +/-10 V. "
             "LP: the physical-limit linear program's time and its bound; per evaluation: the engine's solve time "
             f"over its evaluations. Target: the 100-sample delay compiles in <= {TARGET_100_S:g} s.", ""]
    for key, rows in tables.items():
        label, field, what = heads[key]
        lines += [f"### {what}", "", f"| {label} | compile (s) | LP (s) | LP share | bound (s) | evaluations | "
                  "per evaluation (ms) | verdict | settling (s) |", "|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if "error" in r:
                why = r["error"].replace("|", "\\|")  # a message quoting |z| must not split the table's cells
                lines.append(f"| {r[field]:g} | {_f(r['wall_s'], '{:.2f}')} | - | - | - | - | - | error: {why} | - |")
                continue
            share = r["lp_s"] / r["wall_s"] if r["wall_s"] else None
            lines.append(f"| {r[field]:g} | {r['wall_s']:.2f} | {r['lp_s']:.3f} | {_f(share, '{:.0%}')} | "
                         f"{_f(r['bound_s'], '{:.4g}')} | {_f(r['evaluations'], '{:d}')} | "
                         f"{_f(r['per_evaluation_ms'], '{:.3f}')} | {r['verdict']} | {_f(r['settling_s'], '{:.4g}')} |")
        if key == "order" and any("unstable" in r.get("error", "") for r in rows):
            lines += ["", "An order the plant loader refuses: a plant file's model is a polynomial pair, and np.roots "
                      "of the expanded n-fold pole (z - e^-Ts)^n spreads it by about eps^(1/n) relative "
                      "(0.1 at n = 16), beyond the unit circle, which the loader reports as an undeclared unstable "
                      "pole."]
        lines.append("")
    return "\n".join(lines)


def warm_up() -> None:
    """One small compile: imports, numba's cached kernels and first-call costs out of the tables."""
    compile_once(_plant_lag("lag-warm", 0.02, 2), "lag-warm", 10.0, 8.0)


def run(tables=("delay", "order", "length"), delays=DELAYS, orders=ORDERS, lengths=LENGTHS_S, rows_out=None) -> str:
    """Run the tables; their Markdown for ``benchmarks/RESULTS.md`` (``rows_out``: a dict to fill with the rows).

    Parameters
    ----------
    tables : tuple of {"delay", "order", "length"}
    delays : sequence of int
        Input dead time, samples (Ts = 20 ms).
    orders : sequence of int
        n of 1/(s + 1)^n (Ts = 0.1 s).
    lengths : sequence of float
        Scenario durations, s.
    rows_out : dict, optional

    Returns
    -------
    str
        Markdown: one table per entry of ``tables`` (times in s, per evaluation in ms).
    """
    warm_up()
    fns = {"delay": lambda: delay_table(delays), "order": lambda: order_table(orders),
           "length": lambda: length_table(lengths)}
    got = {k: fns[k]() for k in tables}
    if rows_out is not None:
        rows_out.update(got)
    return markdown(got)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", action="append", choices=("delay", "order", "length"))
    ap.add_argument("--delays", type=int, nargs="+", default=list(DELAYS))
    ap.add_argument("--orders", type=int, nargs="+", default=list(ORDERS))
    ap.add_argument("--lengths", type=float, nargs="+", default=list(LENGTHS_S))
    ap.add_argument("--json", help="also write the rows as JSON to this file")
    a = ap.parse_args(argv)
    rows: dict = {}
    print(run(tuple(a.table or ("delay", "order", "length")), a.delays, a.orders, a.lengths, rows))
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
