"""C export of a committed controller (PID, LQR, MPC), and the replay that checks it against the verified run.

What is exported is what the lock certifies, nothing else: :func:`prepare` reads the committed
certificate ``controllers/<spec>.json``, refuses a family with no C form, a failed verdict and a
lock that no longer holds (:func:`synth.lock.check_locked`: hashes of spec and plants, and the
re-verification), and only then :func:`render_c` writes the law. Every linear family is realised
in the certificate as a two-input state space (a PID too: integrator, derivative filter and, with a
``measurement_filter``, that filter's two stages), so one generator covers them all:

    u_cmd = C xc + Dr r + Dy y
    u     = min(max(u_cmd, u_min), u_max)
    xc'   = A xc + Br r + By y + Baw (u - u_cmd)

(README "One sample of the closed loop" with a strictly proper plant.) The C code evaluates it
term by term in the order of the simulator kernel (:func:`synth.sim.closedloop._one_loop`, the
one that produced the certificate's trajectories), dropping only the terms whose coefficient is
exactly zero (``s + 0 * x == s`` for finite x), so a double build reproduces the verified voltage
to the bit (the replay measures 0 V; below 1e-12 V on a plant with feedthrough, whose algebraic loop the
kernel solves in another order). The Makefile turns off fused multiply-add for
the same reason.

``<stem>_init_bumpless(r, y, u)`` is :func:`synth.sim.hybrid.bumpless_state` (the gripper
sequence's switch): that function is linear in (r, y, u) for a given controller, so it is
evaluated here on the unit inputs and the C code computes ``x = M_r r + M_y y + M_u u`` at
run time from those three constant vectors.

``--float`` writes the same law in float (integrators summed with compensation), but only after
:mod:`synth.export.rounding` has run its float operations on the verified scenarios within
``REPLAY_TOL_V["float"]``: an observer realised in controllable canonical form does not survive
24 bits, and such a law is refused rather than written.

:func:`replay` builds the harness the export writes (``replay.c``) and runs it on scenario CSVs
(``synth verify --out``'s columns t, r, y, u, u_cmd); :func:`replay_exported` first re-simulates
the committed lock into a temporary directory with the writer ``synth verify --out`` uses.

An MPC is not its linear state space (that is its unconstrained linearisation): :mod:`synth.export.mpc_c`
writes OSQP's embedded code of the verified QP law under ``osqp/`` and synth's wrapper with the same API
(one instance per process: the QP workspace is static). Its replay holds the closed-form samples to
``REPLAY_TOL_V`` and the QP samples to twice the QP's error bound from OSQP's tolerances
(:func:`synth.families.mpc.qp_error_bound`) plus that, and :func:`replay_exported` requires the lock's
QP solves, fallbacks and (double) worst iterations. ``--float`` for an MPC builds the float law (OSQP's
``OSQP_USE_FLOAT``) and replays it at export (:func:`mpc_float_check`, needs make and cc): written only
within ``REPLAY_TOL_V["float"]`` on the closed-form samples, twice the bound plus that on the QP samples,
and with the lock's QP solves and fallbacks.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
import subprocess
import tempfile
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..version import __version__
from ..certificate import read_certificate, trajectories_of
from ..errors import InputError
from ..families import REGISTRY, design_from_entry
from ..jsonio import dumps
from ..lock import LockCheck, check_locked
from ..problem import DesignProblem
from ..report.files import csv_text, staged_directory, write_text_atomic
from ..sim.closedloop import DiscreteSS, two_input
from ..sim.hybrid import bumpless_state
from ..spec.load import load_problem
from .ctext import CFLAGS, MPC_TIMING_PASSES, REPLAY_HELPERS_C, REPLAY_READ_C, REPLAY_TOL_V, SCALARS
from .ctext import lit as _lit
from .mpc_c import MPCLaw, lock_counts, mpc_law, parse_replay_mpc, render_mpc
from .rounding import float_replay_error

__all__ = ["REPLAY_TOL_V", "CFLAGS", "LinearLaw", "MPCLaw", "CExport", "linear_law", "bumpless_matrices", "c_stem",
           "prepare", "float_check", "render_c", "export_c", "write_scenario_csvs", "replay", "replay_exported"]

# REPLAY_TOL_V (synth.export.ctext): max |u_C - u_verified| a replay may show, V -- double: the verified
# arithmetic (rounding only); float: every coefficient and product rounded to 24 bits (a float law beyond it
# is not written at all); an MPC's QP samples: twice the QP's error bound plus that.
DEFAULT_REPETITIONS = 64  # steps per timed sample in the harness: spreads clock_gettime's own cost (~20 ns)


@dataclass(frozen=True)
class LinearLaw:
    """A certified linear controller as the C code computes it (two inputs r, y; every signal per sample).

    Attributes
    ----------
    A : ndarray, shape (n, n)
        State transition of the controller state xc.
    Br, By : ndarray, shape (n,)
        Input vectors of r and of the measurement y (state per output unit).
    C : ndarray, shape (n,)
        Output row, V per unit of state.
    Dr, Dy : float
        Feedthrough of r and y, V per output unit.
    Baw : ndarray, shape (n,)
        Back-calculation vector: adds ``Baw (u - u_cmd)`` to the state update.
    u_min, u_max : float
        Actuator limits, V.
    Ts : float
        Sample time, s.
    """

    A: np.ndarray
    Br: np.ndarray
    By: np.ndarray
    C: np.ndarray
    Dr: float
    Dy: float
    Baw: np.ndarray
    u_min: float
    u_max: float
    Ts: float

    @property
    def n(self) -> int:
        return int(self.A.shape[0])

    def ss(self) -> DiscreteSS:
        """The law as the two-input :class:`~synth.sim.closedloop.DiscreteSS` the simulators take."""
        return DiscreteSS(self.A, np.column_stack([self.Br, self.By]).reshape(self.n, 2), self.C,
                          np.array([self.Dr, self.Dy]))


@dataclass
class CExport:
    """One spec ready for export: its committed certificate, re-checked, and the law it certifies."""

    spec: str
    stem: str                  # C identifier prefix: <stem>_state, <stem>_step ...
    lock: Path                 # controllers/<spec>.json
    lock_sha256: str
    certificate: dict
    check: LockCheck           # the re-verification (its trajectories are what --replay compares with)
    problem: DesignProblem
    law: "LinearLaw | MPCLaw"  # MPC: synth.export.mpc_c.MPCLaw

    @property
    def family(self) -> str:
        return self.certificate["controller"]["type"]


def c_stem(spec: str | Path) -> str:
    """The C prefix of a spec: its file stem with ``-`` (and anything else no C identifier holds) as ``_``."""
    s = re.sub(r"[^A-Za-z0-9_]", "_", Path(spec).stem)
    return s if re.match(r"[A-Za-z_]", s) else f"c_{s}"


def _has_c_form(family: str) -> bool:
    # a family whose certificate is rebuilt from its parameters is not the state space it records (that
    # is its unconstrained linearisation): MPC has its own C form (synth.export.mpc_c: OSQP's embedded
    # code and a wrapper); every other family is exactly its state space
    fam = REGISTRY.get(family)
    return fam is not None and (family == "mpc" or getattr(fam, "rebuild", None) is None)


def linear_law(cert: dict, where: str = "certificate") -> LinearLaw:
    """The linear law of a certificate's controller entry (the realisation :func:`design_from_entry` rebuilds).

    Raises
    ------
    InputError
        The family has no C form, or a coefficient or limit is not finite.
    """
    entry = cert.get("controller")
    if entry is None:
        raise InputError(f"{where}: the certificate holds no controller")
    if not _has_c_form(entry["type"]):
        raise InputError(f"{where}: no C form for {entry['type']} controllers yet (a linear family, pid or lqr, "
                         "exports)")
    design = design_from_entry(entry)
    ss = design.controller
    B2, D2 = two_input(ss)
    n = ss.n
    A = np.asarray(ss.A, float).reshape(n, n)
    C = np.asarray(ss.C, float).reshape(n)
    aw = np.zeros(n) if design.anti_windup is None else np.asarray(design.anti_windup, float).reshape(n)
    act = cert["actuator"]
    law = LinearLaw(A, B2[:, 0].copy(), B2[:, 1].copy(), C, float(D2[0]), float(D2[1]), aw,
                    float(act["min_V"]), float(act["max_V"]), float(entry["Ts"]))
    nums = np.concatenate([A.ravel(), law.Br, law.By, C, aw, [law.Dr, law.Dy, law.u_min, law.u_max, law.Ts]])
    if not np.all(np.isfinite(nums)):
        raise InputError(f"{where}: the controller or its voltage limits hold a non-finite number: no C form")
    if not law.u_min < law.u_max:
        raise InputError(f"{where}: actuator limits {law.u_min:g} V, {law.u_max:g} V are not an interval")
    return law


def bumpless_matrices(law: LinearLaw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M_r, M_y, M_u) with ``bumpless_state(law, (r, y), u) == M_r r + M_y y + M_u u``.

    :func:`synth.sim.hybrid.bumpless_state` (every non-integrating mode at its steady value for
    the input, the integrator mode taking whatever makes the output u; least squares and a
    least-norm correction when the modes are defective or there is no integrator) is linear in
    (r, y, u): its branches depend on the controller only. So its values at the unit inputs are
    the closed form the C code evaluates at run time.

    Returns
    -------
    M_r, M_y : ndarray, shape (n,)
        State per unit of r and of y (output unit).
    M_u : ndarray, shape (n,)
        State per V of the voltage to take over at.
    """
    ss = law.ss()
    return (bumpless_state(ss, np.array([1.0, 0.0]), 0.0), bumpless_state(ss, np.array([0.0, 1.0]), 0.0),
            bumpless_state(ss, np.array([0.0, 0.0]), 1.0))


def prepare(spec: str | Path, controllers: str | Path = "controllers") -> CExport:
    """Read and re-check the committed certificate of ``spec``; everything the export needs, or an error.

    Parameters
    ----------
    spec : str or Path
        The spec file; its lock is ``controllers/<stem>.json``.
    controllers : str or Path
        Directory of the lock certificates.

    Raises
    ------
    InputError
        No spec or no lock, a lock that is not a certificate, a family with no C form, a certificate
        whose verdict is ``fail``, or a lock that no longer holds (changed spec or plant, values that moved).
    """
    spec = str(spec)
    if not Path(spec).is_file():
        raise InputError(f"{spec}: no such spec file")
    lock = Path(controllers) / f"{Path(spec).stem}.json"
    if not lock.is_file():
        raise InputError(f"{spec}: no committed certificate {lock}: run 'synth compile {spec}' and commit it")
    cert = read_certificate(lock)
    entry = cert.get("controller")
    if entry is None:
        raise InputError(f"{lock}: the certificate holds no controller (verdict {cert.get('verdict')})")
    if not _has_c_form(entry["type"]):  # before the re-verification: it would not change the answer
        raise InputError(f"{lock}: no C form for {entry['type']} controllers yet (pid, lqr and mpc export)")
    if cert.get("verdict") == "fail":
        raise InputError(f"{lock}: the certificate's verdict is fail: a controller that does not meet its spec is "
                         "not exported")
    res = check_locked(spec, controllers)
    if not res.ok or res.verification is None:
        raise InputError(f"{lock}: the committed certificate no longer holds, so it is not exported: "
                         + "; ".join(res.messages[:4]) + ("; ..." if len(res.messages) > 4 else ""))
    problem = load_problem(spec)
    if problem.spec_sha256 != cert["spec_sha256"]:  # the spec changed between the check and now
        raise InputError(f"{spec} changed while it was exported: try again")
    if entry["type"] == "mpc":
        law = mpc_law(cert, problem, str(lock))
    else:
        law = linear_law(cert, str(lock))
    return CExport(spec, c_stem(spec), lock, hashlib.sha256(lock.read_bytes()).hexdigest(), cert, res, problem, law)


# ----------------------------------------------------------------------------------------------------------
# C text
# ----------------------------------------------------------------------------------------------------------
def _sum(terms, real: str) -> str | None:
    """``c0 * v0 + c1 * v1 + ...`` left to right (C's + associates left, as the kernel's loop adds).

    A term with coefficient exactly 0 is left out (for finite v, ``s + 0 * v == s``); a coefficient
    of +-1 is the variable itself (``1 * v == v``, ``s + -1 * v == s - v``, exactly). None when no term is left.
    """
    out = ""
    for c, var in terms:
        c = float(c)
        if c == 0.0:
            continue
        body = var if abs(c) == 1.0 else f"{_lit(abs(c), real)} * {var}"
        out += ("-" if c < 0 else "") + body if not out else (" - " if c < 0 else " + ") + body
    return out or None


def _numbers(entry: dict) -> list[tuple[str, float]]:
    """The family's scalar parameters of a controller entry (for the header), in the entry's order."""
    return [(k, float(v)) for k, v in entry.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool) and k != "Ts"]


def _compensated(law: LinearLaw, real: str) -> list[int]:
    """States whose update a float build sums with compensation (Kahan): the integrators (A[i][i] == 1).

    In float an integrator of magnitude 10 rounds every increment to 1e-6 and keeps the error: in
    a replay (open loop, nothing corrects it) the LQR's integrator then drifts 2e-4 V off the
    verified run. Carrying the lost low part in a second float makes the increments exact to
    float rounding of the increment itself. A double build adds as the simulator does, nothing else.
    """
    return [i for i in range(law.n) if law.A[i, i] == 1.0] if real == "float" else []


def _feedthrough(src: CExport) -> str:
    """``"D = 0.0275 mm/V"`` for the verified plants with direct feedthrough ("" when every one is strictly proper)."""
    pr = src.problem
    plants = pr.plants or (pr.plant,)
    out = []
    for p in plants:
        D = float(pr.with_plant(p).plant_ss().D) if len(plants) > 1 else float(pr.plant_ss().D)
        if D != 0.0:
            out.append(f"{p.name}: D = {D:.6g} {p.output_unit}/V")
    return "; ".join(out)


def _header(src: CExport, real: str) -> str:
    c, p, law = src.certificate, src.problem.plant, src.law
    comp = _compensated(law, real)
    entry, S, U = c["controller"], src.stem, src.stem.upper()
    unit = p.output_unit + (" (an assumption of the plant file: see its notes)" if p.output_unit_assumed else "")
    plants = [r["name"] for r in c.get("plants", []) if r.get("role") != "design_sample"]
    params = ", ".join(f"{k} {v!r}" for k, v in _numbers(entry))
    order = entry.get("state_order") or ("integrator, derivative filter" if src.family == "pid" else "see the certificate")
    n = law.n
    lines = [
        f"/* {S}.h -- generated by synth {__version__} from the committed certificate {src.lock.as_posix()}; do not edit,",
        f" * re-export ('synth export {src.spec} --lang c{' --float' if real == 'float' else ''}').",
        " *",
        f" * spec        {c['spec']}",
        f" * sha256      {c['spec_sha256']}",
        f" * certificate {src.lock.as_posix()} (sha256 {src.lock_sha256})",
        f" * plant       {c['plant']} ({p.path}, sha256 {c['plant_sha256']}, form {c['plant_form_used']})"
        + (f"; verified on {', '.join(plants)}" if len(plants) > 1 else ""),
        f" * Ts          {law.Ts!r} s: call {S}_step once per sample, Ts apart",
        f" * verdict     {c['verdict']} (re-verified by synth.lock.check_locked at export)",
        f" * family      {src.family}" + (f" ({c['method']})" if c.get("method") else ""),
        f" * parameters  {params}" if params else " * parameters  -",
        f" * units       r, y in {unit} (the plant's output unit); u in V, saturated to [{law.u_min:g}, {law.u_max:g}] V",
        f" * scalar      {real}" + (": coefficients rounded to float, arithmetic in float (integrators summed with "
                                    "compensation); the replay holds it within "
                                    f"{REPLAY_TOL_V['float']:g} V of the verified double run" if real == "float" else
                                    ": the verified arithmetic, term by term in the simulator's order"),
        " *",
        " * One sample (README \"One sample of the closed loop\", strictly proper plant: y is measured",
        " * before the returned u is applied):",
        " *     u_cmd = C xc + Dr r + Dy y",
        " *     u     = min(max(u_cmd, u_min), u_max)          the voltage to apply",
        " *     xc'   = A xc + Br r + By y + Baw (u - u_cmd)  back-calculation while the voltage is clamped",
        " *",
        f" * Reentrant: all state is in {S}_state; the functions read and write nothing else (no globals, no",
        " * dynamic allocation, no library calls), so any number of controllers run side by side, one state each.",
        " * Inputs are not checked: a NaN in stays in the state until the next init.",
    ]
    feed = _feedthrough(src)
    if feed:
        lines += [
            " *",
            f" * The plant model has direct feedthrough ({feed}): the verified loop solved u = sat(u_cmd(y(u)))",
            " * in closed form. On a rig y is sampled before u(k) is applied, so it holds D u(k-1), not the D u(k)",
            " * the verified loop assumed; the replay feeds the CSV's y (which holds D u(k)) and agrees to 1e-12 V.",
        ]
    lines += [
        " */",
        f"#ifndef {U}_H",
        f"#define {U}_H",
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        f"#define {U}_NSTATES {n}",
        f"#define {U}_TS {_lit(law.Ts, real)}        /* s */",
        f"#define {U}_U_MIN ({_lit(law.u_min, real)})  /* V */",
        f"#define {U}_U_MAX ({_lit(law.u_max, real)})  /* V */",
        "",
        f"typedef struct {{ {real} x[{max(n, 1)}]; /* controller state xc"
        + (f" ({n}: {order})" if n else " (none: this law is static; x is unused)") + " */"
        + (f" {real} c[{len(comp)}]; /* float rounding carried by the integrator(s) x{', x'.join(map(str, comp))} */"
           if comp else "") + f" }} {S}_state;",
        "",
        f"void   {S}_init({S}_state *s);                         /* at rest, as verified */",
        f"void   {S}_init_bumpless({S}_state *s, {real} r, {real} y, {real} u); /* take over at u */",
        f"{real:<6s} {S}_step({S}_state *s, {real} r, {real} y);     /* the applied, saturated voltage */",
        "",
        "/* init_bumpless: the state at rest for constant r, y whose output is u (V, within the limits): every",
        " * non-integrating mode at its steady value, the integrator taking up the difference -- the computation",
        " * of the gripper sequence's bumpless switch (synth.sim.hybrid.bumpless_state), in closed form. With",
        " * r == y the output then stays at u; with r != y it starts at u and the integrator moves it. */",
        "",
        "#ifdef __cplusplus",
        "}",
        "#endif",
        "",
        f"#endif /* {U}_H */",
        "",
    ]
    return "\n".join(lines)


def _source(src: CExport, real: str) -> str:
    law, S, U = src.law, src.stem, src.stem.upper()
    n = law.n
    M_r, M_y, M_u = bumpless_matrices(law)
    xs = [f"x{i}" for i in range(n)]
    u_c = _sum(zip(law.C, xs), real)
    u_d = _sum([(law.Dr, "r"), (law.Dy, "y")], real)
    use_du = bool(np.any(law.Baw != 0.0))
    comp = _compensated(law, real)
    rows = []
    for i in range(n):
        # the kernel's order: Br r + By y + Baw (u - u_cmd), then + A[i][j] x[j] for j = 0, 1, ...
        terms = [(law.Br[i], "r"), (law.By[i], "y"), (law.Baw[i], "du")] + list(zip(law.A[i], xs))
        if i in comp:  # the increment without the integrator's own term, added to it last (below)
            terms = [t for j, t in enumerate(terms) if j != 3 + i]
        rows.append(_sum(terms, real) or _lit(0.0, real))
    used = set(re.findall(r"\b(x\d+|r|y)\b", " ".join([u_c or "", u_d or ""] + rows + [xs[i] for i in comp])))
    step = [f"{real} {S}_step({S}_state *s, {real} r, {real} y)", "{"]
    step += [f"    const {real} {x} = s->x[{i}];" for i, x in enumerate(xs) if x in used]
    step.append(f"    {real} u_cmd, u{', du' if use_du else ''};")
    step += [f"    (void){v};" for v in ("r", "y") if v not in used]
    step.append("")
    if u_c is None:
        step.append(f"    u_cmd = {u_d or _lit(0.0, real)};")
    else:
        step.append(f"    u_cmd = {u_c};")
        if u_d is not None:
            step.append(f"    u_cmd += {u_d};  /* added as one sum, as the simulator does */")
    step += ["    u = u_cmd;",
             f"    if (u > {U}_U_MAX) u = {U}_U_MAX;",
             f"    else if (u < {U}_U_MIN) u = {U}_U_MIN;"]
    if use_du:
        step.append("    du = u - u_cmd;  /* nonzero only while the voltage is clamped: back-calculation */")
    for i, row in enumerate(rows):
        if i not in comp:
            step.append(f"    s->x[{i}] = {row};")
            continue
        k = comp.index(i)
        step += [f"    {{   /* integrator x{i}' = x{i} + d, compensated (Kahan): c[{k}] holds what float lost of the "
                 "increments */",
                 f"        const {real} d = ({row}) - s->c[{k}];",
                 f"        const {real} t = x{i} + d;",
                 f"        s->c[{k}] = (t - x{i}) - d;",
                 f"        s->x[{i}] = t;",
                 "    }"]
    step += ["    return u;", "}"]

    bl = [f"void {S}_init_bumpless({S}_state *s, {real} r, {real} y, {real} u)", "{"]
    brows = [_sum([(M_r[i], "r"), (M_y[i], "y"), (M_u[i], "u")], real) or _lit(0.0, real) for i in range(n)]
    bused = set(re.findall(r"\b(r|y|u)\b", " ".join(brows)))
    bl += [f"    (void){v};" for v in ("r", "y", "u") if v not in bused]
    bl += [f"    s->x[{i}] = {row};" for i, row in enumerate(brows)] or [f"    s->x[0] = {_lit(0.0, real)};"]
    bl += [f"    s->c[{k}] = {_lit(0.0, real)};" for k in range(len(comp))]
    bl.append("}")

    init = [f"void {S}_init({S}_state *s)", "{"]
    init += [f"    s->x[{i}] = {_lit(0.0, real)};" for i in range(max(n, 1))]
    init += [f"    s->c[{k}] = {_lit(0.0, real)};" for k in range(len(comp))]
    init.append("}")

    head = [
        f"/* {S}.c -- generated by synth {__version__} from {src.lock.as_posix()}; do not edit. The law and its",
        f" * provenance are in {S}.h.",
        " *",
        (" * Coefficients are the certificate's realisation rounded to float, each written in the fewest digits"
         "\n * that name that float. Each sum is in the order synth's simulator adds it (synth/sim/closedloop.py),"
         "\n * except that an integrator adds its increment last, with compensation; terms with a zero coefficient"
         "\n * are left out. synth.export.rounding runs these float operations at export: the law is written only"
         "\n * when they stay within 1e-4 V of the verified run." if real == "float" else
         " * Coefficients are the certificate's realisation to 17 significant digits (the doubles exactly).\n"
         " * Each sum is written in the order synth's simulator adds it (synth/sim/closedloop.py), so the\n"
         " * rounding is the verified run's; terms with a zero coefficient are left out (exact for finite\n"
         " * inputs)."),
        " * Compile without fused multiply-add (-ffp-contract=off): each product is rounded on its own.",
        " */",
        f'#include "{S}.h"',
        "",
    ]
    bl_doc = ["/* x = M_r r + M_y y + M_u u: synth.sim.hybrid.bumpless_state is linear in (r, y, u), these are its",
              " * values at the unit inputs, computed at export. */"]
    return "\n".join(head + init + [""] + bl_doc + bl + [""] + step) + "\n"


def _makefile(src: CExport, real: str) -> str:
    S = src.stem
    return f"""# Makefile -- generated by synth {__version__} for {S} ({src.family}, {real}); see {S}.h.
#   make          lib{S}.a
#   make replay   the replay harness: ./replay [-n REPS] scenario.csv (see replay.c)
CC      = cc
AR      = ar
# -ffp-contract=off: no fused multiply-add, so each product is rounded as in the verified simulation
CFLAGS  = {CFLAGS}
LDLIBS  = -lm

all: lib{S}.a

lib{S}.a: {S}.o
\t$(AR) rcs $@ {S}.o

{S}.o: {S}.c {S}.h
\t$(CC) $(CFLAGS) -c {S}.c -o $@

replay: replay.c {S}.h lib{S}.a
\t$(CC) $(CFLAGS) replay.c -o $@ -L. -l{S} $(LDLIBS)

clean:
\trm -f {S}.o lib{S}.a replay

.PHONY: all clean
"""


_REPLAY_C = r"""/* replay.c -- generated by synth @VERSION@: replays scenario CSVs through @S@_step (@REAL@); see @S@.h.
 *
 * usage: ./replay [-n REPS] [FILE.csv]          no FILE (or "-"): standard input
 *
 * The CSV is what `synth verify --out` writes: header t,r,y,u,u_cmd, one sample per row, 17 digits.
 * An optional sixth column `noise` (written by `synth export --replay` for a scenario with
 * measurement noise) is added to y: the controller saw y + noise. From @S@_init, every row's r and
 * y go through @S@_step; printed are max |u_C - u_CSV| (V) and the time per step (ns): each row's
 * step is repeated REPS times on a copy of the state between two clock_gettime(CLOCK_MONOTONIC)
 * reads, which spreads the clock's own cost over REPS steps (the copy is counted with the step).
 */
""" + REPLAY_HELPERS_C + r"""int main(int argc, char **argv)
{
    const char *path = NULL;
    long reps = 64;
    int i, cols;
    FILE *in = stdin;
    char line[LINE_CHARS];
    long lineno = 1;
    rows_t rows = {NULL, NULL, NULL, NULL, 0, 0};
    @S@_state s, w;
    double maxd = 0.0, acc = 0.0, *times;
    size_t k, worst = 0;
    volatile double sink;

    for (i = 1; i < argc; i++) {
        if (strcmp(argv[i], "-n") == 0 && i + 1 < argc) {
            char *end;
            reps = strtol(argv[++i], &end, 10);
            if (*end != '\0' || reps < 1) {
                fprintf(stderr, "replay: -n wants a positive number of repetitions\n");
                return 2;
            }
        } else if (path == NULL) {
            path = argv[i];
        } else {
            fprintf(stderr, "usage: %s [-n REPS] [FILE.csv]\n", argv[0]);
            return 2;
        }
    }
""" + REPLAY_READ_C + r"""
    /* the replay: the controller from rest, fed the file's r and y, against the file's u */
    @S@_init(&s);
    for (k = 0; k < rows.n; k++) {
        double d = fabs((double)@S@_step(&s, (@REAL@)rows.r[k], (@REAL@)rows.y[k]) - rows.u[k]);
        if (d > maxd || d != d) {
            maxd = d;
            worst = k;
        }
    }

    /* the time per step, along the same trajectory */
    times = malloc(rows.n * sizeof *times);
    if (times == NULL) {
        fprintf(stderr, "replay: out of memory\n");
        return 2;
    }
    @S@_init(&s);
    for (k = 0; k < rows.n; k++) {
        struct timespec t0, t1;
        long j;
        @REAL@ r = (@REAL@)rows.r[k], y = (@REAL@)rows.y[k];
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (j = 0; j < reps; j++) {
            w = s;
            acc += (double)@S@_step(&w, r, y);
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        times[k] = elapsed_ns(&t0, &t1) / (double)reps;
        (void)@S@_step(&s, r, y);
    }
    sink = acc;
    (void)sink;
    qsort(times, rows.n, sizeof *times, by_value);

    printf("scalar @REAL@\n");
    printf("rows %lu\n", (unsigned long)rows.n);
    printf("max_abs_du_V %.17g\n", maxd);
    printf("worst_row %lu\n", (unsigned long)worst);
    printf("worst_t_s %.17g\n", rows.t[worst]);
    printf("repetitions %ld\n", reps);
    printf("step_ns_median %.3f\n", rows.n % 2 ? times[rows.n / 2] : 0.5 * (times[rows.n / 2 - 1] + times[rows.n / 2]));
    printf("step_ns_p99 %.3f\n", times[(size_t)ceil(0.99 * (double)rows.n) - 1]);
    printf("step_ns_max %.3f\n", times[rows.n - 1]);
    free(times);
    free(rows.t);
    free(rows.r);
    free(rows.y);
    free(rows.u);
    return 0;
}
"""


def _replay_c(src: CExport, real: str) -> str:
    return _REPLAY_C.replace("@S@", src.stem).replace("@REAL@", real).replace("@VERSION@", __version__)


def _manifest(src: CExport, real: str, files: list[str]) -> str:
    c, law = src.certificate, src.law
    return dumps({"synth_version": __version__, "lang": "c", "scalar": real, "stem": src.stem, "family": src.family,
                  "spec": c["spec"], "spec_sha256": c["spec_sha256"], "certificate": src.lock.as_posix(),
                  "certificate_sha256": src.lock_sha256, "verdict": c["verdict"], "plant": c["plant"],
                  "output_unit": src.problem.plant.output_unit, "Ts": law.Ts,
                  "actuator": {"min_V": law.u_min, "max_V": law.u_max}, "states": law.n,
                  "replay_tolerance_V": REPLAY_TOL_V[real], "cflags": CFLAGS, "files": files}) + "\n"


def render_c(src: CExport, scalar: str = "double") -> dict[str, str]:
    """Every file of the C export of ``src``, by name: header, source, Makefile, replay harness, manifest.

    Parameters
    ----------
    src : CExport
        A prepared spec (:func:`prepare`).
    scalar : {"double", "float"}
        The C type of the API, the state and the arithmetic.
    """
    if scalar not in SCALARS:
        raise InputError(f"scalar type {scalar!r}: expected one of {', '.join(SCALARS)}")
    if src.family == "mpc":
        return render_mpc(src, scalar)
    S = src.stem
    files = {f"{S}.h": _header(src, scalar), f"{S}.c": _source(src, scalar), "Makefile": _makefile(src, scalar),
             "replay.c": _replay_c(src, scalar)}
    files["export.json"] = _manifest(src, scalar, sorted(files))
    return files


def export_c(specs, out: str | Path, controllers: str | Path = "controllers", scalar: str = "double") -> list:
    """Export the committed controller of every spec as C into ``out/<stem>/``: all of them, or nothing.

    Every spec is checked first (:func:`prepare`); one that cannot be exported stops the whole
    export before anything is written. Each directory is written beside its target and renamed
    into place at the end (an existing export of the same stem is replaced).

    Parameters
    ----------
    specs : iterable of str or Path
    out : str or Path
        Output directory; the export of ``specs/a-b.yaml`` goes to ``out/a_b/``.
    controllers : str or Path
        Directory of the lock certificates.
    scalar : {"double", "float"}

    Returns
    -------
    list of (CExport, Path)
        Each spec's prepared export and the directory written.

    Raises
    ------
    InputError
        Naming every spec that cannot be exported and why; nothing is written.
    """
    if scalar not in SCALARS:
        raise InputError(f"scalar type {scalar!r}: expected one of {', '.join(SCALARS)}")
    specs = [str(s) for s in specs]
    done, errors, seen = [], [], {}
    for spec in specs:
        try:
            src = prepare(spec, controllers)
        except InputError as exc:
            errors.append(str(exc))
            continue
        if src.stem in seen:
            errors.append(f"{spec}: its C name {src.stem} is also that of {seen[src.stem]}")
            continue
        if scalar == "float" and src.family == "mpc":
            fc = mpc_float_check(src)
            if not fc["passed"]:
                errors.append(
                    f"{spec}: no float form for this mpc: built in float (OSQP_USE_FLOAT) and replayed, "
                    f"{fc['why']} (max |du| {fc['max_abs_du_V']:.3g} V; limit {REPLAY_TOL_V['float']:g} V on a "
                    "closed-form sample, twice the QP bound plus that on a QP sample, and the lock's QP solves "
                    "and fallbacks) -- export it in double")
                continue
        elif scalar == "float":
            fc = float_check(src)
            if not fc["passed"]:
                big = float(np.max(np.abs(np.concatenate([src.law.A.ravel(), src.law.By, src.law.C]))))
                errors.append(
                    f"{spec}: no float form for this {src.family} realisation: rounded to float it moves u by "
                    f"{fc['max_abs_du_V']:.3g} V from the verified run ({fc['scenario']}; limit "
                    f"{REPLAY_TOL_V['float']:g} V) -- coefficients up to {big:.3g} cancel to volts, and 24 bits do "
                    "not hold that; export it in double")
                continue
        seen[src.stem] = spec
        done.append(src)
    if errors:
        if len(specs) == 1:
            raise InputError(errors[0] + "; nothing written")
        raise InputError(f"{len(errors)} of {len(specs)} specs cannot be exported, so nothing was written:\n  "
                         + "\n  ".join(errors))
    out = Path(out)
    written = []
    with ExitStack() as stack:  # every directory staged; all renamed into place only once all are written
        for src in done:
            final = out / src.stem
            tmp = stack.enter_context(staged_directory(final))
            for name, text in render_c(src, scalar).items():
                (tmp / name).parent.mkdir(parents=True, exist_ok=True)  # an MPC's osqp/ tree
                (tmp / name).write_text(text, encoding="utf-8")
            written.append((src, final))
    return written


def _scenario_columns(src: CExport) -> list[tuple[str, dict]]:
    """(name, CSV columns) of every re-simulated scenario; ``noise`` only where the spec adds measurement noise."""
    ver = src.check.verification
    by_name = {sc.name: sc for sc in src.problem.scenarios}
    out = []
    for s, tr in zip(ver.scenarios, trajectories_of(ver)):
        cols = dict(tr)
        sc = by_name.get(s.name.split("@")[0])  # a multi-plant spec runs every scenario on each plant: name@plant
        if sc is not None and np.any(np.asarray(sc.noise) != 0.0):
            cols["noise"] = np.asarray(sc.noise, float)
        out.append((s.name, cols))
    return out


def float_check(src: CExport) -> dict:
    """The float build's largest |u_float - u_verified| (V) on every re-simulated scenario, without a compiler.

    :func:`synth.export.rounding.float_replay_error` runs the float C code's operations in float32
    on what the replay harness would feed it.

    Returns
    -------
    dict
        ``max_abs_du_V`` (V), ``scenario`` (the worst), ``per_scenario`` ({name: V}), ``passed``
        (within ``REPLAY_TOL_V["float"]``).
    """
    if src.family == "mpc":  # OSQP's iterations in float: built and replayed (mpc_float_check)
        return mpc_float_check(src)
    cols = _scenario_columns(src)
    errs = float_replay_error(src.law, _compensated(src.law, "float"),
                              [(c["r"], np.asarray(c["y"]) + c.get("noise", 0.0), c["u"]) for _, c in cols])
    per = {name: e for (name, _), e in zip(cols, errs)}
    worst = max(per, key=lambda k: (math.isnan(per[k]), per[k])) if per else None
    top = per[worst] if worst is not None else 0.0
    return {"max_abs_du_V": top, "scenario": worst, "per_scenario": per,
            "passed": all(e <= REPLAY_TOL_V["float"] for e in errs)}


def write_scenario_csvs(src: CExport, directory: str | Path) -> list[Path]:
    """Write the re-simulated scenarios of ``src``'s lock as CSVs, as ``synth verify --out`` does.

    The columns are t (s), r, y (output unit), u, u_cmd (V) at 17 digits, from the same writer
    (:func:`synth.report.files.csv_text` on :func:`synth.certificate.trajectories_of`). A scenario
    with measurement noise gets a sixth column ``noise``: its y is the plant output, the controller
    saw y + noise, and the noise is the spec's seeded draw (README "Scenarios"), so the replay
    feeds exactly what the verified controller saw.

    Returns
    -------
    list of Path
        One CSV per scenario, in the spec's order.
    """
    directory = Path(directory)
    paths = []
    for name, cols in _scenario_columns(src):
        path = directory / f"{name}.csv"
        write_text_atomic(path, csv_text(cols))
        paths.append(path)
    return paths


def _run(cmd: list[str], what: str) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(cmd, capture_output=True, text=True, check=False)
    except FileNotFoundError:
        raise InputError(f"{what}: {cmd[0]} not found (the replay builds with make and cc)") from None


def replay(export_dir: str | Path, csv_paths, *, repetitions: int = DEFAULT_REPETITIONS) -> dict:
    """Build an export's replay harness and run it on scenario CSVs.

    Parameters
    ----------
    export_dir : str or Path
        A directory :func:`export_c` wrote (``out/<stem>/``); ``make replay`` runs in it.
    csv_paths : iterable of str or Path
        Scenario CSVs (header t,r,y,u,u_cmd[,noise]).
    repetitions : int
        Steps per timed sample (the clock's cost is spread over them).

    Returns
    -------
    dict
        ``scalar``, ``tolerance_V``, ``passed`` (every scenario within the tolerance),
        ``max_abs_du_V`` (worst over the files, V) and ``scenarios``: per CSV its ``name``,
        ``csv``, ``rows``, ``max_abs_du_V`` (V), ``worst_t_s`` (s) and ``step_ns`` (``median``,
        ``p99``, ``max``: the C step's time, ns).

    Raises
    ------
    InputError
        Not an export directory, the harness does not build, or it refuses a CSV.
    """
    export_dir = Path(export_dir)
    man = export_dir / "export.json"
    if not man.is_file():
        raise InputError(f"{export_dir}: not a synth C export (no export.json)")
    manifest = json.loads(man.read_text(encoding="utf-8"))
    scalar, mpc = manifest["scalar"], manifest.get("family") == "mpc"
    mk = _run(["make", "-s", "-C", str(export_dir), "replay"], f"{export_dir}")
    if mk.returncode != 0:
        raise InputError(f"{export_dir}: 'make replay' failed:\n{(mk.stderr or mk.stdout).strip()[-3000:]}")
    # an MPC step is not repeatable on a copy of its state (static QP workspace): the harness runs the whole
    # trajectory this many times instead, each step timed alone
    reps = min(int(repetitions), MPC_TIMING_PASSES) if mpc else int(repetitions)
    rows = []
    for p in csv_paths:
        p = Path(p)
        run = _run([str((export_dir / "replay").resolve()), "-n", str(reps), str(p)], str(p))
        if run.returncode != 0:
            raise InputError(f"{p}: the replay harness refused it: {run.stderr.strip()}")
        kv = dict(line.split(" ", 1) for line in run.stdout.splitlines() if " " in line)
        row = {"name": p.stem, "csv": str(p), "rows": int(kv["rows"]), "max_abs_du_V": float(kv["max_abs_du_V"]),
               "worst_t_s": float(kv["worst_t_s"]), "repetitions": int(kv["repetitions"]),
               "step_ns": {q: float(kv[f"step_ns_{q}"]) for q in ("median", "p99", "max")}}
        if mpc:
            row.update(parse_replay_mpc(kv))
            # every row within its own tolerance (closed form 1e-9 V; QP twice its bound): a NaN is outside
            row["passed"] = row["outside"] == 0 and row["max_abs_du_V"] == row["max_abs_du_V"]
        rows.append(row)
    tol = REPLAY_TOL_V[scalar]
    worst = max((r["max_abs_du_V"] for r in rows), default=0.0)
    out = {"scalar": scalar, "tolerance_V": tol, "max_abs_du_V": worst,
           "passed": all(r["max_abs_du_V"] <= tol for r in rows),  # a NaN fails
           "scenarios": rows}
    if mpc:
        out["family"] = "mpc"
        out["passed"] = all(r["passed"] for r in rows)
        out["closed_form_max_abs_du_V"] = max((r["closed_form"]["max_abs_du_V"] for r in rows), default=0.0)
        out["qp_max_abs_du_V"] = max((r["qp"]["max_abs_du_V"] for r in rows), default=0.0)
        out["qp_tolerance_max_V"] = max((r["qp"]["tolerance_max_V"] for r in rows), default=0.0)
    return out


def replay_exported(src: CExport, export_dir: str | Path, *, repetitions: int = DEFAULT_REPETITIONS) -> dict:
    """Re-simulate ``src``'s committed lock into a temporary directory and :func:`replay` every scenario.

    The trajectories are the re-verification :func:`prepare` made (:func:`synth.lock.check_locked`,
    the one ``synth verify --out`` writes), so the C law is compared with the certified run.
    """
    with tempfile.TemporaryDirectory(prefix="synth-replay-") as d:
        rep = replay(export_dir, write_scenario_csvs(src, d), repetitions=repetitions)
    if rep.get("family") == "mpc":  # the C law must also make the verified run's QP decisions
        want = lock_counts(src.certificate)
        for r in rep["scenarios"]:
            w = want.get(r["name"], {})
            got = {"qp_solves": r["qp"]["rows"] + r["qp"]["fallback_rows"], "qp_failures": r["qp"]["fallback_rows"]}
            if rep["scalar"] == "double":  # the same OSQP arithmetic: the same iterations (float: its own)
                got["qp_iterations_max"] = r["qp"]["iterations_max"]
            r["lock_counts"], r["c_counts"] = w, got
            r["counts_agree"] = all(w.get(k) == v for k, v in got.items())
            if not r["counts_agree"]:
                r["passed"] = False
        rep["passed"] = all(r["passed"] for r in rep["scenarios"])
    return rep


def mpc_float_check(src, scalar: str = "float") -> dict:
    """Build the ``scalar`` export of an MPC in a temporary directory and replay every re-simulated scenario.

    An MPC's float law cannot be emulated without its compiler (OSQP's iterations in float), so the
    check compiles it (needs ``make`` and ``cc``). It passes when every closed-form sample is within
    ``REPLAY_TOL_V[scalar]`` of the verified voltage, every QP sample within twice its qp_bound plus that,
    and the C law solves and falls back on the samples the lock counts (QP solves and fallbacks per scenario).

    Returns
    -------
    dict
        ``passed``, ``max_abs_du_V``, ``scenario`` (the worst), ``per_scenario`` ({name: V}), ``counts_agree``,
        ``why`` (the first reason it failed, or None).
    """
    import shutil
    if shutil.which("make") is None or shutil.which("cc") is None:
        return {"passed": False, "max_abs_du_V": float("nan"), "scenario": None, "per_scenario": {},
                "counts_agree": False, "why": "the check of an mpc float law builds it, and make or cc is missing"}
    with tempfile.TemporaryDirectory(prefix="synth-mpc-float-") as d:
        out = Path(d) / src.stem
        for name, text in render_mpc(src, scalar).items():
            (out / name).parent.mkdir(parents=True, exist_ok=True)
            (out / name).write_text(text, encoding="utf-8")
        rep = replay(out, write_scenario_csvs(src, Path(d) / "csv"), repetitions=1)
    want = lock_counts(src.certificate)
    per, why, agree = {}, None, True
    for r in rep["scenarios"]:
        per[r["name"]] = r["max_abs_du_V"]
        w = want.get(r["name"], {})
        if (w.get("qp_solves"), w.get("qp_failures")) != (r["qp"]["rows"] + r["qp"]["fallback_rows"],
                                                          r["qp"]["fallback_rows"]):
            agree = False
            why = why or (f"{r['name']}: {r['qp']['rows'] + r['qp']['fallback_rows']} QP solves, "
                          f"{r['qp']['fallback_rows']} fallbacks in {scalar}; the lock: {w.get('qp_solves')}, "
                          f"{w.get('qp_failures')}")
        if not r["passed"]:
            why = why or (f"{r['name']}: {r['outside']} samples outside their tolerance (closed form "
                          f"{r['closed_form']['max_abs_du_V']:.3g} V, QP {r['qp']['max_abs_du_V']:.3g} V)")
    worst = max(per, key=lambda k: (per[k] != per[k], per[k])) if per else None
    return {"passed": bool(rep["passed"] and agree), "max_abs_du_V": per[worst] if worst else 0.0, "scenario": worst,
            "per_scenario": per, "counts_agree": agree, "why": why}
