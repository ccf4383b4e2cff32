"""C export of a committed MPC: OSQP's embedded code of the verified QP law, and synth's wrapper around it.

The verified law is the one OSQP's generated code runs (:mod:`synth.families.mpc`, "embedded law"):
:func:`mpc_law` rebuilds it from the lock (the re-checked certificate), and :func:`render_mpc` writes

* ``osqp/``: OSQP's code generator's output for a freshly set-up solver of that law
  (:mod:`synth.export.osqp_code`: embedded mode 1, workspace ``<stem>_qp_*``, every OSQP name as
  ``<stem>_osqp_*``), built with ``-std=c99`` (OSQP's own warnings allowed). Its settings are the lock's
  ``law.solver``, the ADMM step rho included: the design's, chosen at design time and certified
  (``law.embedded.rho``; :func:`mpc_law` refuses a rebuilt law whose settings differ from the lock's);
* ``<stem>.h``, ``<stem>.c``: the sample of the verified law -- observer (current form), the closed
  form U = KU z, and only when it violates a bound the QP: q = -H U (l, u only with a slew limit),
  warm start from the shifted plan, ``osqp_solve``, the fallback (the shifted previous plan) when
  the status is not 'solved', and the saturation -- with the API of the linear exports
  (``<stem>_init``, ``<stem>_init_bumpless``, ``<stem>_step``), built with
  ``-std=c99 -Wall -Wextra -Werror``;
* ``Makefile`` (``lib<stem>.a`` from both), ``replay.c``, ``export.json``.

The OSQP workspace is static: an MPC has one instance per process (not reentrant), and
``<stem>_init`` resets it (x = z = y = 0, duals included), as :meth:`MPCController.reset` does.

Replay (``replay.c``, the same CSVs as the linear exports): per sample the C law's voltage against
the verified one. Where the closed form was applied both compute the same affine map (different
summation order only): 1e-9 V. Where a QP was solved both are OSQP runs that returned 'solved', each
within :func:`synth.families.mpc.qp_error_bound` of the QP's exact solution u* -- evaluated in C at the
sample's ||q||_inf -- so they may differ by twice that bound (plus 1e-9 V); at a fallback by twice the
bound of the plan it shifted. The bound assumes the two laws see the same QP at the sample (the same
state), which the 1e-9 V on every closed-form sample, and the QP counts equal to the lock's, confirm.
With a slew limit (general constraints) no bound is derived and QP samples are held to 1e-9 V too.

``--float``: OSQP's code generated with ``use_float`` (``OSQP_USE_FLOAT``) and the wrapper in float. No
numpy emulation reproduces OSQP's iterations in float, so :func:`synth.export.c.mpc_float_check` builds
that law and replays it at export: it is written only within 1e-4 V of the verified run on the
closed-form samples, twice the QP bound plus 1e-4 V on the QP samples, and with the lock's QP solves and
fallbacks (ipmc3's MPC: 1e-5 V; ipmc1's and ipmc2's hit the iteration limit on most QP samples in float,
up to 3 V off, and are refused).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..version import __version__
from ..errors import InputError
from ..families.mpc import EMBEDDED_FORM, MPCController
from ..jsonio import dumps
from ..sim.hybrid import bumpless_state
from .ctext import CFLAGS, REPLAY_HELPERS_C, REPLAY_READ_C, REPLAY_TOL_V, lit
from .osqp_code import OSQP_SUBDIR, generate

__all__ = ["MPCLaw", "mpc_law", "render_mpc", "MPC_CFLAGS_OSQP", "parse_replay_mpc", "lock_counts"]

MPC_CFLAGS_OSQP = "-std=c99 -O2 -ffp-contract=off"   # OSQP's generated sources (its warnings are its own)
QP_SLACK_V = 1e-12                                     # the closed form's slack on every bound (as the Python law)


@dataclass(eq=False)
class MPCLaw:
    """The verified MPC law as the C wrapper computes it.

    Attributes
    ----------
    n : int
        States of its linear equivalent: observer [x; d] (n_plant + 1) and u_prev.
    n_plant, N, m : int
        Plant order, horizon (QP variables), QP constraints (N, or 2N with a slew limit).
    Aa, Ba, Ca, M : ndarray
        Observer: xf = xa + M (y - Ca xa); xa' = Aa xf + Ba u.
    KU : ndarray, shape (N, n_plant + 2)
        Closed form U = KU z, z = [xf[:n]; r - d; u_prev] (output disturbance) or [xf[:n]; r; u_prev + d]
        and U - d (input disturbance).
    H : ndarray, shape (N, N)
        QP Hessian: the QP's linear term is q = -H U.
    bumpless : tuple of ndarray
        (M_r, M_y, M_u): the linear equivalent's at-rest state for (r, y) whose output is u.
    """

    n: int
    n_plant: int
    N: int
    m: int
    Aa: np.ndarray
    Ba: np.ndarray
    Ca: np.ndarray
    M: np.ndarray
    KU: np.ndarray
    H: np.ndarray
    disturbance: str
    u_min: float
    u_max: float
    Ts: float
    slew: float | None
    settings: dict
    bound: dict
    bumpless: tuple
    controller: MPCController = field(repr=False)


def mpc_law(cert: dict, problem, where: str) -> MPCLaw:
    """The MPC law of a (re-checked) lock, rebuilt from its parameters as ``synth verify`` rebuilds it."""
    from ..certificate import design_from_certificate
    design = design_from_certificate(cert, problem)
    c: MPCController = design.runner
    law = cert["controller"].get("law") or {}
    if (law.get("embedded") or {}).get("form") != EMBEDDED_FORM:
        raise InputError(f"{where}: the MPC law is not the embedded OSQP law: recompile with --relock")
    if not c.solver.has_capability("OSQP_CAPABILITY_CODEGEN"):
        import osqp
        raise InputError(f"{where}: the installed OSQP ({osqp.__version__}) has no code generator: no C form for an mpc")
    certified = law.get("solver") if isinstance(law.get("solver"), dict) else {}
    for key in ("rho", "max_iter", "eps_abs", "eps_rel", "alpha", "sigma", "check_termination"):
        have, want = c.settings.get(key), certified.get(key)
        if not (isinstance(want, (int, float)) and isinstance(have, (int, float))
                and math.isclose(float(have), float(want), rel_tol=1e-9, abs_tol=0.0)):
            raise InputError(f"{where}: the rebuilt MPC law runs OSQP with {key} {have!r}, the lock certifies "
                             f"{want!r}: recompile with --relock")
    lin = design.controller
    bl = tuple(np.asarray(bumpless_state(lin, w, u), float) for w, u in
               ((np.array([1.0, 0.0]), 0.0), (np.array([0.0, 1.0]), 0.0), (np.array([0.0, 0.0]), 1.0)))
    out = MPCLaw(n=c.n + 2, n_plant=c.n, N=c.N, m=c.m, Aa=np.asarray(c.Aa, float), Ba=np.asarray(c.Ba0, float),
                 Ca=np.asarray(c.Ca0, float), M=np.asarray(c.Mk0, float), KU=np.asarray(c.KU, float),
                 H=np.asarray(c.Hfull, float), disturbance=c.disturbance, u_min=float(c.umin), u_max=float(c.umax),
                 Ts=float(c.Ts), slew=None if c.slew is None else float(c.slew), settings=dict(c.settings),
                 bound=c.qp_error_constants(), bumpless=bl, controller=c)
    nums = np.concatenate([out.Aa.ravel(), out.Ba, out.Ca, out.M, out.KU.ravel(), out.H.ravel(), *bl])
    if not np.all(np.isfinite(nums)):
        raise InputError(f"{where}: the MPC law holds a non-finite number: no C form")
    return out


# ----------------------------------------------------------------------------------------------------------
def _lit(v, real):
    return lit(float(v), real)


def _array(name: str, a: np.ndarray, real: str) -> str:
    a = np.asarray(a, float)
    if a.ndim == 1:
        body = ", ".join(_lit(v, real) for v in a)
        return f"static const {real} {name}[{a.size}] = {{{body}}};"
    rows = ",\n    ".join("{" + ", ".join(_lit(v, real) for v in row) + "}" for row in a)
    return f"static const {real} {name}[{a.shape[0]}][{a.shape[1]}] = {{\n    {rows}\n}};"


def _rho_line(entry: dict) -> str:
    """How the lock's rho was chosen, for the header (``law.embedded.rho.chosen``), on comment-safe lines."""
    rec = ((entry.get("law") or {}).get("embedded") or {}).get("rho") or {}
    text = str(rec.get("chosen", "as certified")).replace("*/", "* /")
    grid = rec.get("grid")
    if grid:
        text += " (grid " + ", ".join(f"{g:g}" for g in grid) + "; law.embedded.rho of the lock)"
    words, lines, cur = text.split(), [], ""
    for w in words:
        if cur and len(cur) + 1 + len(w) > 92:
            lines.append(cur)
            cur = w
        else:
            cur = f"{cur} {w}" if cur else w
    lines.append(cur)
    return "\n *             ".join(lines)


def _header(src, real: str) -> str:
    c, p, law = src.certificate, src.problem.plant, src.law
    S, U = src.stem, src.stem.upper()
    entry = c["controller"]
    unit = p.output_unit + (" (an assumption of the plant file: see its notes)" if p.output_unit_assumed else "")
    st = law.settings
    iters = [s["metrics"].get("qp_iterations_max", 0) for s in c["verification"]["scenarios"]]
    solves = sum(s["metrics"].get("qp_solves", 0) for s in c["verification"]["scenarios"])
    fails = sum(s["metrics"].get("qp_failures", 0) for s in c["verification"]["scenarios"])
    lines = [
        f"/* {S}.h -- generated by synth {__version__} from the committed certificate {src.lock.as_posix()}; do not edit,",
        f" * re-export ('synth export {src.spec} --lang c').",
        " *",
        f" * spec        {c['spec']}",
        f" * sha256      {c['spec_sha256']}",
        f" * certificate {src.lock.as_posix()} (sha256 {src.lock_sha256})",
        f" * plant       {c['plant']} ({p.path}, sha256 {c['plant_sha256']}, form {c['plant_form_used']})",
        f" * Ts          {law.Ts!r} s: call {S}_step once per sample, Ts apart",
        f" * verdict     {c['verdict']} (re-verified by synth.lock.check_locked at export)",
        f" * family      mpc: horizon {law.N}, q {entry.get('q')!r}, rho {entry.get('rho')!r}, sigma {entry.get('sigma')!r}, "
        f"{law.disturbance} disturbance",
        f" * units       r, y in {unit} (the plant's output unit); u in V, saturated to [{law.u_min:g}, {law.u_max:g}] V",
        f" * scalar      {real}" + (": OSQP built with OSQP_USE_FLOAT (its workspace rounded to float), the wrapper in float;"
                                    "\n *             synth built and replayed it at export: within "
                                    f"{REPLAY_TOL_V['float']:g} V of the verified run on closed-form samples,\n"
                                    f" *             twice qp_bound + {REPLAY_TOL_V['float']:g} V on QP samples, the "
                                    "lock's QP solves and fallbacks" if real == "float" else
                                    ": the verified arithmetic (OSQP's C code, as the verified solver runs it)"),
        " *",
        " * One sample (the verified law, synth.families.mpc; README \"C export\"):",
        " *     xf    = xa + M (y - Ca xa)                      observer, current form",
        " *     U     = KU z                                    the unconstrained plan, in closed form",
        f" *     if U violates a bound (by more than {QP_SLACK_V:g} V): the QP, by OSQP's embedded code (embedded mode 1):",
        " *         q = -H U" + (", l and u from u_prev" if law.slew is not None else " (l, u: the constant box)")
        + ", warm start x = (U_prev[1..N-1], U_prev[N-1]), solve;",
        f" *         status 'solved': U = x, every entry within {law.bound['snap']:.3g} V of a limit (or beyond) on it;",
        " *         otherwise the fallback U = the shifted previous plan",
        " *     u     = clip(U[0]);  xa' = Aa xf + Ba u;  u_prev = u",
        f" * OSQP        {st['max_iter']} iterations at most, eps_abs {st['eps_abs']:g}, eps_rel {st['eps_rel']:g}, fixed rho "
        f"{st['rho']!r}, sigma {st['sigma']:g}, alpha {st['alpha']:g},",
        f" *             termination checked every {st['check_termination']} iterations (unscaled residuals), "
        "no adaptive rho, no polishing",
        f" * rho         {_rho_line(entry)}",
        f" * verified    {solves} QP solves over the scenarios, at most {max(iters) if iters else 0} iterations, "
        f"{fails} fallbacks",
        " *",
        f" * NOT reentrant: the QP workspace (OSQP's, {S}_qp_solver) is static, so there is one {S} per",
        f" * process: one {S}_state, {S}_init before the first step (it resets the workspace: x = z = y = 0,",
        " * duals included), and a copy of the state does not copy the workspace. Several different exported",
        f" * controllers link into one binary: OSQP's names are prefixed ({S}_osqp_*, {S}_qp_*).",
        " * The OSQP code under osqp/ is OSQP's (Apache-2.0, https://osqp.org), generated for this law.",
        " */",
        f"#ifndef {U}_H",
        f"#define {U}_H",
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        f"#define {U}_NSTATES {law.n}   /* observer [x; d] and u_prev: the states of the linear equivalent */",
        f"#define {U}_HORIZON {law.N}",
        f"#define {U}_TS {_lit(law.Ts, real)}        /* s */",
        f"#define {U}_U_MIN ({_lit(law.u_min, real)})  /* V */",
        f"#define {U}_U_MAX ({_lit(law.u_max, real)})  /* V */",
        "",
        "typedef struct {",
        f"    {real} xa[{law.n_plant + 1}];      /* observer: predicted [x; d] */",
        f"    {real} u_prev;      /* the voltage of the previous sample, V */",
        f"    {real} plan[{law.N}];   /* the last plan U, V: warm start and fallback */",
        "    long   k;           /* samples since init */",
        "    /* this sample's QP, for the rig's logs (read only) */",
        "    int    qp;          /* 1: the closed form violated a bound and OSQP was called */",
        "    int    qp_iterations;",
        "    int    qp_status;   /* OSQP's status value (1 solved) */",
        "    int    fallback;    /* 1: the QP was not solved, the shifted previous plan was applied */",
        f"    {real} qp_bound;    /* V: bound on |u - u*| from OSQP's termination criteria (0 closed form; see {S}.c) */",
        f"    {real} plan_bound;  /* V: the same for every entry of the plan */",
        "    long   qp_solves, qp_failures;  /* since init */",
        "    int    qp_iterations_max;",
        f"}} {S}_state;",
        "",
        f"void   {S}_init({S}_state *s);                         /* at rest, as verified */",
        f"void   {S}_init_bumpless({S}_state *s, {real} r, {real} y, {real} u); /* take over at u */",
        f"{real:<6s} {S}_step({S}_state *s, {real} r, {real} y);     /* the applied, saturated voltage */",
        "",
        "/* init_bumpless: the state of the unconstrained law's linear equivalent at rest for constant r, y whose",
        " * output is u (synth.sim.hybrid.bumpless_state, in closed form: every non-integrating mode at its steady",
        " * value, the disturbance estimate taking up the difference), the plan at u, the QP workspace reset. With",
        " * r == y and u inside the limits the output then stays at u. */",
        "",
        "#ifdef __cplusplus",
        "}",
        "#endif",
        "",
        f"#endif /* {U}_H */",
        "",
    ]
    return "\n".join(lines)


def _source(src, real: str) -> str:
    law, S, U = src.law, src.stem, src.stem.upper()
    n, NX, NZ, N, m = law.n_plant, law.n_plant + 1, law.n_plant + 2, law.N, law.m
    k = law.bound
    M_r, M_y, M_u = law.bumpless
    L = lambda v: _lit(v, real)  # noqa: E731
    out_d = law.disturbance == "output"
    lines = [
        f"/* {S}.c -- generated by synth {__version__} from {src.lock.as_posix()}; do not edit. The law and its",
        f" * provenance are in {S}.h; the QP is OSQP's embedded code under {OSQP_SUBDIR}/.",
        " *",
        " * Coefficients are the verified law's (synth.families.mpc.MPCController, rebuilt from the lock) at 17",
        " * significant digits. The closed form and the observer agree with the verified (numpy) arithmetic to",
        " * rounding; OSQP runs the same C code as the verified solver.",
        " *",
        " * qp_bound (V): OSQP stops when ||x - z|| <= eps_p and ||P x + q + y|| <= eps_d (unscaled, infinity",
        " * norms; z in the box, y in its normal cone at z), so z solves the QP with the linear term moved by",
        " * at most eps_d + ||P|| eps_p, and the QP's solution moves with q as a projection in the P norm:",
        " *   |clip(x)_0 - u*| <= eps_p + sqrt((P^-1)_00) sqrt(N) (eps_d / sqrt(lmin(P)) + sqrt(lmax(P)) eps_p),",
        " * plus SNAP for an entry put on a limit,",
        " * with eps_p <= (eps_abs + eps_rel Umax) / (1 - eps_rel), eps_d <= (eps_abs + eps_rel (||P|| (Umax + eps_p)",
        " * + ||q||)) / (1 - eps_rel), Umax = max |u limit| (synth.families.mpc.qp_error_bound)."
        + ("" if k["derived"] else " Not derived with a slew limit (general constraints): qp_bound is 0 there."),
        " */",
        "#include <math.h>",
        f'#include "{S}.h"',
        '#include "osqp.h"',
        f'#include "{S}_qp_workspace.h"',
        "",
        f"#define NP {n}   /* plant states */",
        f"#define NX {NX}   /* observer states [x; d] */",
        f"#define NZ {NZ}   /* closed-form inputs */",
        f"#define NH {N}   /* horizon: QP variables */",
        f"#define NC {m}   /* QP constraints */",
        f"#define SOLVER {S}_qp_solver",
        "",
        _array("AA", law.Aa, real),
        _array("BA", law.Ba, real),
        _array("CA", law.Ca, real),
        _array("MK", law.M, real),
        _array("KU", law.KU, real),
        _array("HQ", law.H, real),
        _array("BL_R", M_r, real),
        _array("BL_Y", M_y, real),
        _array("BL_U", M_u, real),
        "",
        f"#define SLACK {L(QP_SLACK_V)}",
        f"#define SNAP {L(law.bound['snap'])}   /* V: a QP plan entry this close to a limit is put on it */",
        f"#define EPS_ABS {L(k['eps_abs'])}",
        f"#define EPS_REL {L(k['eps_rel'])}",
        f"#define EPS_P {L(k['eps_p'])}",
        f"#define U_ABS_MAX {L(k['u_abs_max'])}",
        f"#define P_NORM_INF {L(k['P_norm_inf'])}",
        f"#define SQRT_LMIN {L(np.sqrt(k['lambda_min']))}",
        f"#define SQRT_LMAX {L(np.sqrt(k['lambda_max']))}",
        f"#define SQRT_N {L(np.sqrt(k['N']))}",
        f"#define C_U {L(k['c0'])}",
        f"#define C_PLAN {L(k['c_max'])}",
    ]
    if law.slew is not None:
        lines.append(f"#define DU_MAX {L(law.slew * law.Ts)}   /* V per sample */")
    lines += [
        "",
        f"static {real} clip({real} v)",
        "{",
        f"    return v > {U}_U_MAX ? {U}_U_MAX : (v < {U}_U_MIN ? {U}_U_MIN : v);",
        "}",
        "",
        f"static {real} bound({real} q_inf, {real} c)",
        "{",
    ]
    if k["derived"]:
        lines += [f"    const {real} eps_d = (EPS_ABS + EPS_REL * (P_NORM_INF * (U_ABS_MAX + EPS_P) + q_inf)) / "
                  f"({L(1.0)} - EPS_REL);",
                  "    return SNAP + EPS_P + c * SQRT_N * (eps_d / SQRT_LMIN + SQRT_LMAX * EPS_P);"]
    else:
        lines += ["    (void)q_inf;", "    (void)c;", f"    return {L(0.0)};"]
    lines += [
        "}",
        "",
        "static void reset_qp(void)",
        "{",
        "    OSQPFloat zx[NH], zy[NC];",
        "    int i;",
        "    for (i = 0; i < NH; i++) zx[i] = 0;",
        "    for (i = 0; i < NC; i++) zy[i] = 0;",
        "    osqp_warm_start(&SOLVER, zx, zy);  /* x = z = y = 0, as MPCController.reset */",
        "}",
        "",
        f"static void clear({S}_state *s)",
        "{",
        "    s->k = 0;",
        "    s->qp = s->qp_iterations = s->qp_status = s->fallback = s->qp_iterations_max = 0;",
        f"    s->qp_bound = s->plan_bound = {L(0.0)};",
        "    s->qp_solves = s->qp_failures = 0;",
        "    reset_qp();",
        "}",
        "",
        f"void {S}_init({S}_state *s)",
        "{",
        "    int i;",
        f"    for (i = 0; i < NX; i++) s->xa[i] = {L(0.0)};",
        f"    s->u_prev = {L(0.0)};",
        f"    for (i = 0; i < NH; i++) s->plan[i] = {L(0.0)};",
        "    clear(s);",
        "}",
        "",
        "/* x = M_r r + M_y y + M_u u (the linear equivalent's bumpless state, linear in r, y, u; computed at export) */",
        f"void {S}_init_bumpless({S}_state *s, {real} r, {real} y, {real} u)",
        "{",
        "    int i;",
        "    for (i = 0; i < NX; i++) s->xa[i] = BL_R[i] * r + BL_Y[i] * y + BL_U[i] * u;",
        "    s->u_prev = BL_R[NX] * r + BL_Y[NX] * y + BL_U[NX] * u;",
        "    for (i = 0; i < NH; i++) s->plan[i] = clip(u);",
        "    clear(s);",
        "}",
        "",
        f"{real} {S}_step({S}_state *s, {real} r, {real} y)",
        "{",
        f"    {real} xf[NX], z[NZ], U[NH], e, u, acc;",
        "    int i, j, ok = 1;",
        "",
        "    /* observer, current form: xf = xa + M (y - Ca xa) */",
        f"    acc = {L(0.0)};",
        "    for (j = 0; j < NX; j++) acc += CA[j] * s->xa[j];",
        "    e = y - acc;",
        "    for (i = 0; i < NX; i++) xf[i] = s->xa[i] + MK[i] * e;",
        "    /* the closed form U = KU z */",
        "    for (i = 0; i < NP; i++) z[i] = xf[i];",
    ]
    if out_d:
        lines += ["    z[NP] = r - xf[NP];          /* output disturbance: the target from r - d */",
                  "    z[NP + 1] = s->u_prev;"]
    else:
        lines += ["    z[NP] = r;                   /* input disturbance: the QP in V = U + d */",
                  "    z[NP + 1] = s->u_prev + xf[NP];"]
    lines += [
        "    for (i = 0; i < NH; i++) {",
        f"        acc = {L(0.0)};",
        "        for (j = 0; j < NZ; j++) acc += KU[i][j] * z[j];",
        "        U[i] = acc" + ("" if out_d else " - xf[NP]") + ";",
        f"        if (!(U[i] >= {U}_U_MIN - SLACK && U[i] <= {U}_U_MAX + SLACK)) ok = 0;",
        "    }",
    ]
    if law.slew is not None:
        lines += ["    for (i = 0; i < NH; i++) {",
                  "        const " + real + " d = U[i] - (i ? U[i - 1] : s->u_prev);",
                  "        if (!(fabs(d) <= DU_MAX + SLACK)) ok = 0;",
                  "    }"]
    lines += [
        "    s->qp = !ok;",
        "    s->fallback = s->qp_iterations = s->qp_status = 0;",
        "    if (ok) {",
        f"        s->qp_bound = s->plan_bound = {L(0.0)};",
        "    } else {  /* the QP: only when the closed form violates a bound */",
        "        OSQPFloat q[NH], w[NH];",
        "        const OSQPFloat *x;",
        f"        {real} q_inf = {L(0.0)};",
        "        int finite = 1;",
        "        for (i = 0; i < NH; i++) {",
        f"            acc = {L(0.0)};",
        "            for (j = 0; j < NH; j++) acc += HQ[i][j] * U[j];",
        "            q[i] = -acc;  /* the QP's linear term: U = -H^-1 q is the closed form */",
        "            if (fabs(acc) > q_inf) q_inf = fabs(acc);",
        "        }",
    ]
    if law.slew is None:
        lines.append("        osqp_update_data_vec(&SOLVER, q, OSQP_NULL, OSQP_NULL);  /* the box is constant */")
    else:
        lines += ["        {",
                  "            OSQPFloat l[NC], h[NC];",
                  "            for (i = 0; i < NH; i++) {",
                  f"                l[i] = {U}_U_MIN;",
                  f"                h[i] = {U}_U_MAX;",
                  "                l[NH + i] = -DU_MAX;",
                  "                h[NH + i] = DU_MAX;",
                  "            }",
                  "            l[NH] += s->u_prev;",
                  "            h[NH] += s->u_prev;",
                  "            osqp_update_data_vec(&SOLVER, q, l, h);",
                  "        }"]
    lines += [
        "        for (i = 0; i + 1 < NH; i++) w[i] = s->plan[i + 1];",
        "        w[NH - 1] = s->plan[NH - 1];",
        "        osqp_warm_start(&SOLVER, w, OSQP_NULL);  /* x; z = A x; y as the last solve left it */",
        "        osqp_solve(&SOLVER);",
        "        s->qp_iterations = (int)SOLVER.info->iter;",
        "        s->qp_status = (int)SOLVER.info->status_val;",
        "        s->qp_solves++;",
        "        if (s->qp_iterations > s->qp_iterations_max) s->qp_iterations_max = s->qp_iterations;",
        "        x = SOLVER.solution->x;",
        "        for (i = 0; i < NH; i++) if (!isfinite(x[i])) finite = 0;",
        "        if (SOLVER.info->status_val == OSQP_SOLVED && finite) {",
        "            for (i = 0; i < NH; i++) {  /* within SNAP of a limit (or beyond it): on the limit */",
        f"                const {real} v = ({real})x[i];",
        f"                U[i] = v >= {U}_U_MAX - SNAP ? {U}_U_MAX : (v <= {U}_U_MIN + SNAP ? {U}_U_MIN : v);",
        "            }",
        "            s->qp_bound = bound(q_inf, C_U);",
        "            s->plan_bound = bound(q_inf, C_PLAN);",
        "        } else {  /* the fallback: the shifted previous plan */",
        f"            for (i = 0; i < NH; i++) U[i] = ({real})w[i];",
        "            s->fallback = 1;",
        "            s->qp_failures++;",
        "            s->qp_bound = s->plan_bound;",
        "        }",
        "    }",
        "    u = clip(U[0]);",
        "    for (i = 0; i < NH; i++) s->plan[i] = U[i];",
        "    for (i = 0; i < NX; i++) {",
        f"        acc = {L(0.0)};",
        "        for (j = 0; j < NX; j++) acc += AA[i][j] * xf[j];",
        "        s->xa[i] = acc + BA[i] * u;",
        "    }",
        "    s->u_prev = u;",
        "    s->k++;",
        "    return u;",
        "}",
        "",
    ]
    return "\n".join(lines)


def _makefile(src, real: str, osqp_files: list[str]) -> str:
    S = src.stem
    srcs = sorted(f for f in osqp_files if f.endswith(".c"))
    objs = [f[:-2] + ".o" for f in srcs]
    heads = sorted(f for f in osqp_files if f.endswith(".h"))
    inc = f"-I{OSQP_SUBDIR} -I{OSQP_SUBDIR}/inc/public -I{OSQP_SUBDIR}/inc/private"
    sysinc = f"-isystem {OSQP_SUBDIR} -isystem {OSQP_SUBDIR}/inc/public -isystem {OSQP_SUBDIR}/inc/private"
    rules = "\n".join(f"{o}: {s} $(OSQP_H)\n\t$(CC) $(OSQP_CFLAGS) $(OSQP_INC) -c {s} -o $@\n" for s, o in zip(srcs, objs))
    return f"""# Makefile -- generated by synth {__version__} for {S} (mpc, {real}); see {S}.h.
#   make          lib{S}.a: synth's wrapper {S}.c and OSQP's embedded code under {OSQP_SUBDIR}/
#   make replay   the replay harness: ./replay [-n PASSES] [-o SAMPLES.csv] scenario.csv (see replay.c)
CC      = cc
AR      = ar
# synth's files: every warning an error; no fused multiply-add, so each product is rounded on its own
CFLAGS  = {CFLAGS}
# OSQP's generated sources: C99, its own warnings allowed
OSQP_CFLAGS = {MPC_CFLAGS_OSQP}
OSQP_INC = {inc}
# the wrapper sees OSQP's headers as system headers (their warnings are OSQP's)
OSQP_SYS = {sysinc}
LDLIBS  = -lm

OSQP_H = {" ".join(heads)}
OSQP_O = {" ".join(objs)}

all: lib{S}.a

lib{S}.a: {S}.o $(OSQP_O)
\t$(AR) rcs $@ {S}.o $(OSQP_O)

{S}.o: {S}.c {S}.h $(OSQP_H)
\t$(CC) $(CFLAGS) $(OSQP_SYS) -c {S}.c -o $@

{rules}
replay: replay.c {S}.h lib{S}.a
\t$(CC) $(CFLAGS) replay.c -o $@ -L. -l{S} $(LDLIBS)

clean:
\trm -f {S}.o $(OSQP_O) lib{S}.a replay

.PHONY: all clean
"""


_REPLAY_MAIN = r"""
int main(int argc, char **argv)
{
    const char *path = NULL, *opath = NULL;
    long passes = 16, p;
    int i, cols;
    FILE *in = stdin, *out = NULL;
    char line[LINE_CHARS];
    long lineno = 1;
    rows_t rows = {NULL, NULL, NULL, NULL, 0, 0};
    @S@_state s;
    double maxd = 0.0, cf_max = 0.0, qp_max = 0.0, qp_tol_max = 0.0, qp_ratio = 0.0, fb_max = 0.0;
    double *times, *qtimes = NULL;
    size_t k, worst = 0, cf_rows = 0, qp_rows = 0, fb_rows = 0, outside = 0, nq = 0;
    int iter_max = 0;

    for (i = 1; i < argc; i++) {
        if (strcmp(argv[i], "-n") == 0 && i + 1 < argc) {
            char *end;
            passes = strtol(argv[++i], &end, 10);
            if (*end != '\0' || passes < 1) {
                fprintf(stderr, "replay: -n wants a positive number of passes\n");
                return 2;
            }
        } else if (strcmp(argv[i], "-o") == 0 && i + 1 < argc) {
            opath = argv[++i];
        } else if (path == NULL) {
            path = argv[i];
        } else {
            fprintf(stderr, "usage: %s [-n PASSES] [-o SAMPLES.csv] [FILE.csv]\n", argv[0]);
            return 2;
        }
    }
""" + REPLAY_READ_C + r"""    if (opath != NULL) {
        out = fopen(opath, "w");
        if (out == NULL) {
            perror(opath);
            return 2;
        }
        fprintf(out, "t,u_c,u,qp,iterations,status,fallback,tolerance\n");
    }

    /* the replay: the controller from rest, fed the file's r and y, against the file's u */
    @S@_init(&s);
    for (k = 0; k < rows.n; k++) {
        double uc = (double)@S@_step(&s, (@REAL@)rows.r[k], (@REAL@)rows.y[k]);
        double d = fabs(uc - rows.u[k]), tol = CF_TOL;
        if (!s.qp) {
            cf_rows++;
            if (d > cf_max || d != d) cf_max = d;
        } else {
            /* both runs within bound() of the QP's exact solution: twice the bound, plus rounding */
            tol = (QP_BOUND_DERIVED ? 2.0 * (double)s.qp_bound : 0.0) + CF_TOL;
            if (s.fallback) {
                fb_rows++;
                if (d > fb_max || d != d) fb_max = d;
            } else {
                qp_rows++;
                if (d > qp_max || d != d) qp_max = d;
            }
            if (tol > qp_tol_max) qp_tol_max = tol;
            if (d / tol > qp_ratio || d != d) qp_ratio = d / tol;
            if (s.qp_iterations > iter_max) iter_max = s.qp_iterations;
        }
        if (!(d <= tol)) outside++;
        if (d > maxd || d != d) {
            maxd = d;
            worst = k;
        }
        if (out != NULL)
            fprintf(out, "%.17g,%.17g,%.17g,%d,%d,%d,%d,%.17g\n", rows.t[k], uc, rows.u[k], s.qp, s.qp_iterations,
                    s.qp_status, s.fallback, tol);
    }
    if (out != NULL) fclose(out);

    /* the time per step along the same trajectory: the OSQP workspace is static, so a step cannot be repeated
     * on a copy of the state; instead the whole trajectory runs PASSES times from init, each step timed alone,
     * and a sample's time is its mean over the passes */
    times = calloc(rows.n, sizeof *times);
    qtimes = calloc(rows.n, sizeof *qtimes);
    if (times == NULL || qtimes == NULL) {
        fprintf(stderr, "replay: out of memory\n");
        return 2;
    }
    for (p = 0; p < passes; p++) {
        @S@_init(&s);
        for (k = 0; k < rows.n; k++) {
            struct timespec t0, t1;
            @REAL@ r = (@REAL@)rows.r[k], y = (@REAL@)rows.y[k];
            clock_gettime(CLOCK_MONOTONIC, &t0);
            (void)@S@_step(&s, r, y);
            clock_gettime(CLOCK_MONOTONIC, &t1);
            times[k] += elapsed_ns(&t0, &t1) / (double)passes;
            if (p == 0 && s.qp) qtimes[nq++] = (double)k;  /* the QP samples' rows */
        }
    }
    for (k = 0; k < nq; k++) qtimes[k] = times[(size_t)qtimes[k]];
    qsort(times, rows.n, sizeof *times, by_value);
    if (nq) qsort(qtimes, nq, sizeof *qtimes, by_value);

    printf("scalar @REAL@\n");
    printf("family mpc\n");
    printf("rows %lu\n", (unsigned long)rows.n);
    printf("max_abs_du_V %.17g\n", maxd);
    printf("worst_row %lu\n", (unsigned long)worst);
    printf("worst_t_s %.17g\n", rows.t[worst]);
    printf("closed_form_rows %lu\n", (unsigned long)cf_rows);
    printf("closed_form_max_abs_du_V %.17g\n", cf_max);
    printf("closed_form_tolerance_V %.17g\n", CF_TOL);
    printf("qp_rows %lu\n", (unsigned long)qp_rows);
    printf("qp_max_abs_du_V %.17g\n", qp_max);
    printf("fallback_rows %lu\n", (unsigned long)fb_rows);
    printf("fallback_max_abs_du_V %.17g\n", fb_max);
    printf("qp_tolerance_max_V %.17g\n", qp_tol_max);
    printf("qp_max_ratio %.17g\n", qp_ratio);
    printf("qp_bound_derived %d\n", QP_BOUND_DERIVED);
    printf("qp_iterations_max %d\n", iter_max);
    printf("outside %lu\n", (unsigned long)outside);
    printf("repetitions %ld\n", passes);
    printf("step_ns_median %.3f\n", rows.n % 2 ? times[rows.n / 2] : 0.5 * (times[rows.n / 2 - 1] + times[rows.n / 2]));
    printf("step_ns_p99 %.3f\n", times[(size_t)ceil(0.99 * (double)rows.n) - 1]);
    printf("step_ns_max %.3f\n", times[rows.n - 1]);
    printf("qp_step_ns_median %.3f\n", nq ? (nq % 2 ? qtimes[nq / 2] : 0.5 * (qtimes[nq / 2 - 1] + qtimes[nq / 2])) : 0.0);
    printf("qp_step_ns_max %.3f\n", nq ? qtimes[nq - 1] : 0.0);
    free(times);
    free(qtimes);
    free(rows.t);
    free(rows.r);
    free(rows.y);
    free(rows.u);
    return 0;
}
"""


def _replay_c(src, real: str) -> str:
    helpers = REPLAY_HELPERS_C
    head = (f"/* replay.c -- generated by synth {__version__}: replays scenario CSVs through {src.stem}_step ({real}, "
            f"mpc); see {src.stem}.h.\n"
            " *\n"
            " * usage: ./replay [-n PASSES] [-o SAMPLES.csv] [FILE.csv]      no FILE (or \"-\"): standard input\n"
            " *\n"
            " * The CSV is what `synth verify --out` writes (t,r,y,u,u_cmd[,noise]; noise is added to y). From\n"
            f" * {src.stem}_init every row's r and y go through {src.stem}_step; per row |u_C - u_CSV| is held to\n"
            f" * {REPLAY_TOL_V[real]:g} V where the closed form was applied and, where the C law solved a QP, to twice\n"
            f" * the state's qp_bound (both runs within it of the QP's exact solution) plus {REPLAY_TOL_V[real]:g} V\n"
            " * (see the top of the C file). Printed: the largest |du| of each kind, rows outside their tolerance,\n"
            " * the QP counts, and the time per step (ns; PASSES runs of the whole trajectory from init, each step\n"
            " * timed alone between two clock_gettime(CLOCK_MONOTONIC) reads: the static QP workspace makes a step\n"
            " * unrepeatable on a copy of the state). -o writes every row: t, u_C, u_CSV, qp, iterations, status,\n"
            " * fallback, tolerance.\n"
            " */\n")
    consts = (f"\n#define CF_TOL {REPLAY_TOL_V[real]!r}\n"
              f"#define QP_BOUND_DERIVED {1 if src.law.bound['derived'] else 0}\n")
    body = helpers.replace('#include "@S@.h"\n', '#include "@S@.h"\n' + consts)
    return (head + body + _REPLAY_MAIN).replace("@S@", src.stem).replace("@REAL@", real)


def _manifest(src, real: str, files: list[str]) -> str:
    import osqp
    c, law = src.certificate, src.law
    sc = c["verification"]["scenarios"]
    return dumps({"synth_version": __version__, "lang": "c", "scalar": real, "stem": src.stem, "family": "mpc",
                  "spec": c["spec"], "spec_sha256": c["spec_sha256"], "certificate": src.lock.as_posix(),
                  "certificate_sha256": src.lock_sha256, "verdict": c["verdict"], "plant": c["plant"],
                  "output_unit": src.problem.plant.output_unit, "Ts": law.Ts,
                  "actuator": {"min_V": law.u_min, "max_V": law.u_max}, "states": law.n, "horizon": law.N,
                  "qp_constraints": law.m, "disturbance_model": law.disturbance,
                  "osqp": {"version": osqp.__version__, "embedded_mode": 1, "form": EMBEDDED_FORM,
                           "workspace_prefix": f"{src.stem}_qp_", "symbol_prefix": f"{src.stem}_osqp_",
                           "settings": {k: v for k, v in law.settings.items() if k != "verbose"}},
                  "verified": {s["name"]: {k: s["metrics"].get(k) for k in
                                           ("qp_solves", "qp_iterations_max", "qp_failures")} for s in sc},
                  "qp_error_bound": law.bound,
                  "replay_tolerance_V": {"closed_form": REPLAY_TOL_V["double"],
                                         "qp": "2 qp_bound + 1e-9 (qp_bound per sample, see the C file)"
                                         if law.bound["derived"] else REPLAY_TOL_V["double"]},
                  "cflags": CFLAGS, "osqp_cflags": MPC_CFLAGS_OSQP, "files": files}) + "\n"


def render_mpc(src, scalar: str = "double") -> dict[str, str]:
    """Every file of the C export of an MPC ``src`` (a prepared :class:`synth.export.c.CExport`), by relative path.

    ``scalar`` "float": OSQP's code generated with ``use_float`` (``OSQP_USE_FLOAT`` in its
    osqp_configure.h: every OSQPFloat a float, the workspace rounded to float) and the wrapper in float;
    :func:`synth.export.c.mpc_float_check` decides whether that law may be written.
    """
    S = src.stem
    osqp_files = generate(src.law.controller.fresh_solver(), S, use_float=scalar == "float")
    files = {f"{S}.h": _header(src, scalar), f"{S}.c": _source(src, scalar)}
    files.update(osqp_files)
    files["Makefile"] = _makefile(src, scalar, sorted(osqp_files))
    files["replay.c"] = _replay_c(src, scalar)
    files["export.json"] = _manifest(src, scalar, sorted(files))
    return files


def parse_replay_mpc(kv: dict) -> dict:
    """The MPC harness's printed numbers (``key value`` lines) as the replay row's MPC fields."""
    f = lambda k: float(kv[k])  # noqa: E731
    i = lambda k: int(kv[k])    # noqa: E731
    return {"closed_form": {"rows": i("closed_form_rows"), "max_abs_du_V": f("closed_form_max_abs_du_V"),
                            "tolerance_V": f("closed_form_tolerance_V")},
            "qp": {"rows": i("qp_rows"), "max_abs_du_V": f("qp_max_abs_du_V"), "fallback_rows": i("fallback_rows"),
                   "fallback_max_abs_du_V": f("fallback_max_abs_du_V"), "tolerance_max_V": f("qp_tolerance_max_V"),
                   "max_ratio": f("qp_max_ratio"), "bound_derived": bool(i("qp_bound_derived")),
                   "iterations_max": i("qp_iterations_max"),
                   "step_ns": {"median": f("qp_step_ns_median"), "max": f("qp_step_ns_max")}},
            "outside": i("outside")}


def lock_counts(cert: dict) -> dict:
    """Per scenario the lock's QP counts (what the C law must reproduce)."""
    return {s["name"]: {"qp_solves": s["metrics"].get("qp_solves"), "qp_failures": s["metrics"].get("qp_failures"),
                        "qp_iterations_max": s["metrics"].get("qp_iterations_max")}
            for s in cert["verification"]["scenarios"]}


