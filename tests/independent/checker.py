"""Independent compliance checker for the lock certificates in ``controllers/``.

Nothing here imports ``synth``: the spec, plant and certificate files are read directly, the plant
is built from its plant file, the closed loop is simulated by a plain Python loop written here,
step metrics and margins are recomputed from their definitions (README of the repository), and
every number of the certificate is compared with the recomputed one.  A bug in synth therefore
cannot hide in code shared with the check.

The entry point is :func:`check_certificate`; it collects every disagreement and raises one
:class:`CertificateMismatch` (an ``AssertionError``) whose message lists them, each naming the
certificate file, the scenario (or ``loop``/``plant``/...), the quantity and both values.

Conventions
-----------
* Plant: ``x' = Ap x + Bp u``, ``y = Cp x + Dp u + d`` (V in, output unit out; observable canonical
  form of the plant's num/den here, deliberately not the realisation synth uses).
* Controller (``controller.state_space``): error-driven (``B`` a vector, ``D`` a scalar,
  ``u = C(z) (r - y_m)``) or two-input (``B`` of shape (m, 2), ``D = [Dr, Dy]``, inputs ``r`` and
  ``y_m``).  The certificate's ``num``/``den`` is C(z) of the *feedback path*: for an error-driven
  controller it is the realisation's e -> u transfer function; for a two-input controller it is
  ``-(y_m -> u)``, so that in both cases the loop is ``L = C G`` with negative feedback.
* Back-calculation: ``xc' = Ac xc + Br r + By y_m + Baw (u - u_cmd)``.
* PID (``zoh`` eq. (6-1), ``tustin`` eq. (5-1) as printed), two degrees of freedom:
  ``u = Kc (Kp (b r - y) + Ki I(r - y) + Kd D(c r - y))``; ``num``/``den`` is the feedback path, which
  does not depend on b, c.  Both paths are rebuilt from the parameters (:func:`_check_pid`).
* Saturated mode (voltage clamped): PID and LQR ``A_c - aw C_c``, the controller's own dynamics with
  ``u - u_cmd`` cancelling its output (PID: eigenvalues ``1 - Ts Ka Kc Ki`` and the filter pole; LQR:
  the integrator entry of aw is -Ka, so ``1 - Ka Ki`` is one); MPC the observer error matrix
  ``A_obs (I - M C_obs)``.  Sound: Schur and no negative real eigenvalue (:func:`_check_saturated_mode`).
* Observer noise (``controller.observer_noise`` of LQR and MPC certificates, where present; older locks lack
  it; :func:`_check_observer_noise`): the observer poles' |ln p| / (2 pi Ts) (Hz, a sorted multiset), the fastest
  (``bandwidth_hz``) and 1/(2 pi of it) (``fastest_time_constant_s``), |y_hat / y_m| with the voltage held at
  z = 1 and z = -1 (``estimate_gain_dc``, ``estimate_gain_nyquist``) and |C_fb(-1)| of num/den
  (``feedback_gain_nyquist_V_per_unit``), each to OBSERVER_NOISE_RTOL.  LQR: the observer is the x_hat block of
  the clamped controller ``A_c - aw C_c`` (``A - L C``), and y_hat / y_m = 1 - a(z) / det(zI - A + L C), a the
  plant file's denominator (determinant lemma: no basis needed); MPC: the current-form filter on [x; d] with
  ``A_a = [A 0; 0 1]``, ``C_a = [C 1]`` built from the law's prediction model and the law's gain M.

Requirements and metrics (README definitions, re-derived here)
-------------------------------------------------------------
* Per step (window: the samples from the one before the step to the next event; e, S negated for
  a negative step): overshoot, undershoot ``max(0, -min e) / S * 100`` (``undershoot_max``), 10-90 %
  rise, settling into the band (:func:`step_metrics`).
* Per scenario: ``tracking_error`` (max |r - y| from the first event), ``commanded_voltage``
  (max |u_cmd|, ``commanded_voltage_max``), ``saturated_time`` (samples with ``u <= u_min + 1e-9 V`` or
  ``u >= u_max - 1e-9 V``, times Ts; ``saturated_time_max``; the metric ``saturated_time_s`` is checked
  on every scenario).
* Per loop (every plant of the certificate, design samples included; :func:`loop_requirements`):
  ``closed_loop_stable``; ``phase_margin`` / ``gain_margin`` over every crossover; ``peak_sensitivity``
  (``peak_sensitivity_max``, dimensionless, max): Ms = max over (0, Nyquist] of |1/(1 + L)|, L = C_fb G,
  on a dense grid (thickened around the closed-loop poles as well) with its largest maxima refined
  by bounded scalar maximisation, failed if the loop is unstable; ``crossover`` (``crossover_max``, Hz,
  max): the highest frequency in (0, Nyquist] with |L| >= 1 (last gain crossover; Nyquist when
  |L(-1)| >= 1; 0 when |L| < 1 everywhere), also ``verification.frequency.loop_gain_top_hz``;
  ``zero_steady_state_error``: |1 - T(1)| * 100 <= 1e-6 %, its certificate limit 1e-6.  Multi-plant
  certificates carry them per plant (``plant``).  ``complementary_peak`` (Mt), ``disk_margin`` (balanced),
  ``noise_gain`` (max |C S|) and ``unmodelled_dynamics`` (max |W T| < 1), and the frequency section's fields
  of the same names, are re-derived in ``loop_peaks.py`` (checked where a certificate has them).
* Uncertainty sets: members are checked to belong to their set; ``design_corners: true`` (gain,
  pole_radius) adds the design samples ``<plant>~<perturb>[lo]x<1 - amount>`` and ``[hi]x<1 + amount>``
  (:func:`design_corner`); every member's loop requirements are recomputed against its summary
  (:func:`_check_member_loops`), the worst member's scenarios are simulated (``worst_relative_slack`` =
  the smallest (limit - value)/|limit| (max) or (value - limit)/|limit| (min) over every requirement
  instance, -inf for a non-finite value; its listed failures, values to their 4 printed digits).
  A gain set's ``gain_interval`` (the open interval of stable plant-gain factors) is re-derived by
  bisection on the closed-loop roots, and rounding members of a ``zpk`` plant are redrawn from its
  printed poles, zeros and gain (:mod:`uncertainty_sets`).
* Amplitude checks (``amplitude.py``): the spec's ``amplitude_checks`` re-read, the source scenario chosen, the
  linear range (the design's linear law without limits; an MPC's unconstrained law) and the reach scale
  re-derived; each rung (``<source>~linear``, ``<source>~<c>x-linear``, per member ``@<plant>``) is a scenario
  of its own, simulated here with the true limits and the design's own law (an MPC's QP replayed against
  synth's CSV as for the other scenarios), compared and counted in the verdict like any other; its
  ``metrics.amplitude`` compared at RTOL/ATOL; a missing or extra rung is a problem.  The recorded worst
  uncertainty member's verdict and slack count its rungs too; an MPC's rho record is of the spec's scenarios.
* Non-finite numbers are the strings ``"inf"``, ``"-inf"``, ``"nan"`` (strict JSON is checked).

Verdict and excuses
-------------------
``verdict`` is re-derived (:func:`_check_verdict`): ``pass`` (every requirement met, no proof),
``infeasible_as_expected`` (every proof the spec's ``expect_infeasible`` declares confirmed by the
checker, every failed requirement excused), ``fail`` otherwise; ``passed`` / ``expected_infeasible_ok``
must be ``verdict == "pass"`` / ``"infeasible_as_expected"``.  An ``excused_by`` is accepted on a
failed requirement only: ``steady_state_reachability`` for the step metrics of a step to or from a
level the checker finds unreachable (DC gain times the limits) and for that scenario's
tracking_error / commanded_voltage / saturated_time; ``settling_time_physical_limit`` for the
settling time of the step whose diagnosis the checker's own LP (:func:`settling_lp`) proves.

MPC
---
The law of ``controller.law`` is rebuilt (:class:`MPCLaw`); synth's trajectories come from ``synth
verify SPEC --controllers DIR --out DIR`` run on the certificate file being checked (17 digits).
Replay: synth's y is fed through the checker's observer and law and u is compared per sample with
the exact QP solution (a KKT-certified active set; CLARABEL stands in where the active set finds no
KKT point).  Self-test of the active set against CLARABEL: the active-set point's Frank-Wolfe gap
must be rounding, and the two u_0 must agree within the bound their objective values prove
(:meth:`MPCLaw.distance_bound`); CLARABEL's termination tolerances (on cvxpy's conic form) prove no
bound on u_0, so exceeding the estimate of its accuracy is a note, not a failure.  Tolerance per
sample, derived with the certificates' settings (OSQP's embedded law, ``law.embedded.form`` 'osqp-embedded-1':
``eps_abs = eps_rel = 1e-6``, no polishing, a fixed rho (no adaptive rho), unscaled termination):

* rounding of the unconstrained affine map: ``1e-12 + 100 cond(Ht) eps max(sum |K_i| |arg_i|, 1)``;
* the CSV's rounding propagated through observer and law: ``2 * 0.5e-16 (|h_y|_1 max|y| +
  (|h_u|_1 + 1) max|u|)`` (~1e-15 V with 17 digits);
* where a bound is (nearly) active, OSQP's termination bound (:meth:`MPCLaw.osqp_tolerance`):
  ``2 (eps_p + ||row_0(P_FF^-1)||_1 (eps_d + ||P_F:||_inf eps_p))``, eps_p/eps_d OSQP's primal/dual
  criteria.  Without polishing the returned point is ADMM's iterate, accurate to about the termination
  tolerances; a plan entry within ``law.embedded.snap_V`` (eps_abs + eps_rel max|u limit|, inside eps_p) of a
  limit is put on it, so a saturated voltage is on the limit (the current certificates: up to ~5e-6 V against
  the exact QP at QP samples, at most 0.25 of this bound; ~4e-12 V where the unconstrained minimiser applies).  A fixed rho makes OSQP's iterates independent of timing.

OSQP's ADMM step rho is the design's (chosen at design time, ``law.solver.rho``, stated again with how it
was chosen in ``law.embedded.rho``): any positive number is accepted, and the OSQP bound above is used with
it -- it holds for every rho > 0 (ADMM's y = rho (v - Pi(v)) is in the box's normal cone at z = Pi(v)
only for rho > 0; rho changes how many iterations meeting the criteria takes, not what they prove) and is
refused for any other.  The choice is re-derived from its record (:func:`_check_rho_choice`): the rho
whose complete run has the fewest worst-case iterations (ties: total, then grid order), every stopped
rho's lower bound at least that, and the chosen rho's worst iterations and QP solves those the
scenarios' metrics report.

The closed loop with the checker's exact QP is compared with the certificate's metrics at
tolerances derived from the measured trajectory difference to synth's CSV (twice max |dy|, |du|;
:func:`_mpc_metric_tolerances`).
"""
from __future__ import annotations

import cmath
import copy
import csv
import hashlib
import importlib.util
import io
import json
import math
import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# Mt, the balanced disk margin, the noise gain and max |W T|: re-derived in the sibling module (loaded by path, as
# benchmarks/reference loads this file)
_LP_SPEC = importlib.util.spec_from_file_location("_independent_loop_peaks", Path(__file__).with_name("loop_peaks.py"))
loop_peaks = importlib.util.module_from_spec(_LP_SPEC)
_LP_SPEC.loader.exec_module(loop_peaks)
# the load loop, the noise H2 norm and the load metrics: re-derived in the sibling module (loaded the same way)
_RIG_SPEC = importlib.util.spec_from_file_location("_independent_rig_scenarios",
                                                   Path(__file__).with_name("rig_scenarios.py"))
rig = importlib.util.module_from_spec(_RIG_SPEC)
_RIG_SPEC.loader.exec_module(rig)
rig._CHECKER = sys.modules[__name__]  # what it reads through the checker (quantities, YAML), without importing it
# rounding members of a pole/zero table and the gain interval: the sibling module, loaded the same way
_US_SPEC = importlib.util.spec_from_file_location("_independent_uncertainty_sets",
                                                  Path(__file__).with_name("uncertainty_sets.py"))
uncertainty_sets = importlib.util.module_from_spec(_US_SPEC)
_US_SPEC.loader.exec_module(uncertainty_sets)
# the amplitude checks (the source's steps at the linear range and scaled up): the sibling module, loaded the same way
_AMP_SPEC = importlib.util.spec_from_file_location("_independent_amplitude", Path(__file__).with_name("amplitude.py"))
amplitude = importlib.util.module_from_spec(_AMP_SPEC)
_AMP_SPEC.loader.exec_module(amplitude)
amplitude._CHECKER = sys.modules[__name__]  # its loop simulator, step metrics and scenario type are the checker's
# the MPC law's observer on recorded signals and its closed loop between the QP samples, compiled: the sibling module
_MK_SPEC = importlib.util.spec_from_file_location("_independent_mpc_kernels", Path(__file__).with_name("mpc_kernels.py"))
mpc_kernels = importlib.util.module_from_spec(_MK_SPEC)
sys.modules.setdefault(_MK_SPEC.name, mpc_kernels)  # numba's cache rebuilds a kernel's module by its name
_MK_SPEC.loader.exec_module(sys.modules[_MK_SPEC.name])
mpc_kernels = sys.modules[_MK_SPEC.name]

__all__ = ["ROOT", "RTOL", "ATOL", "CertificateMismatch", "CheckReport", "check_certificate", "certificate_files",
           "quantity", "build_plant", "PlantModel", "read_spec", "SpecData", "Controller", "controller_from_cert",
           "simulate_loop", "rounding_ensemble", "step_metrics", "loop_margins", "closed_loop_matrices", "MPCLaw",
           "loop_requirements", "design_corner",
           "DIFFS", "diff_summary", "number", "load_json", "load_yaml", "mpc_trajectories", "read_csv",
           "settling_lp", "VERDICTS"]

ROOT = Path(__file__).resolve().parents[2]

# Tolerance of re-simulated continuous quantities (metrics, margins, poles).
# Both synth and this checker evaluate the same finite-precision recursion in IEEE double arithmetic;
# they differ only in the plant's state basis (observable canonical form here), the order of
# summation and how the algebraic loop is solved.  Those are rounding errors of ~1e-16 amplified by
# the loop's conditioning (closed-loop poles within 0.01 of the unit circle amplify by ~1e2-1e3), so a
# faithful certificate agrees to ~1e-12; interpolated crossing times are Lipschitz in y (1/slope)
# and stay at that level.  1e-6 relative leaves six orders of magnitude for that, yet is far below
# any change that matters: a 1 % gain change moves the metrics by ~1e-2 relative, a crossing that
# moves by one sample moves by Ts = 4 ms.  1e-9 absolute covers values that are zero up to rounding.
RTOL = 1e-6
ATOL = 1e-9

# Plant coefficients rebuilt from the plant file vs. the certificate's record (brief: 1e-9).
PLANT_RTOL = 1e-9
# C(z) of the realisation vs. num/den, max |difference| / max |C| on the grid (brief: 1e-9).
CONSISTENCY_RTOL = 1e-9
# "integrator rounding" allowance of the consistency check: both poles nearest z = 1 within this of 1
INTEGRATOR_POLE_TOL = 1e-12
# controller.observer_noise (LQR, MPC; :func:`_check_observer_noise`): every number re-derived from the observer's
# matrices, the plant file and num/den, relative to OBSERVER_NOISE_RTOL.  Both sides take eigenvalues of (the same)
# small matrices and evaluate a resolvent or a polynomial at z = +-1, so a faithful certificate agrees to ~1e-11
# (the committed locks: <= 4e-11, the LQR's estimate gains, which the checker takes from the plant file's den
# instead of synth's realisation); a 1 % change of an observer gain moves the figures by ~1e-2.  The absolute
# OBSERVER_NOISE_ATOL (in each number's unit: Hz, s, 1, V per output unit) covers a value that is zero up to
# rounding (a pole at z = 1 is 0 Hz, a zero of C_fb at z = -1).
OBSERVER_NOISE_RTOL = 1e-9
OBSERVER_NOISE_ATOL = 1e-12
# An observer pole with |p| below this is deadbeat (a computation-delay state the filter does not move, say): its
# |ln p| / (2 pi Ts), beyond 1.1/Ts Hz (well past Nyquist, 1/(2 Ts)), is set by rounding (an exact 0 comes out of
# an eigensolver as ~1e-17, a k-fold one as ~eps^(1/k)), so a certificate's value for it is accepted when at least
# that fast.
OBSERVER_DEADBEAT_POLE = 1e-3

NONFINITE = {"inf": math.inf, "+inf": math.inf, "-inf": -math.inf, "nan": math.nan}


class CertificateMismatch(AssertionError):
    """One or more disagreements between a certificate and the independent re-computation."""


# ----------------------------------------------------------------------------------------------
# largest differences seen, per quantity (for the report; filled by every check)
# ----------------------------------------------------------------------------------------------
DIFFS: dict = {}


def _record(quantity_name: str, mine: float, theirs: float, cert: str = "", where: str = "") -> None:
    try:
        a, b = float(mine), float(theirs)
    except (TypeError, ValueError):
        return
    if not (math.isfinite(a) and math.isfinite(b)):
        return
    d = abs(a - b)
    rel = d / max(abs(a), abs(b)) if max(abs(a), abs(b)) > 0 else 0.0
    cur = DIFFS.get(quantity_name)
    if cur is None or d > cur["abs"]:
        DIFFS[quantity_name] = {"abs": d, "rel": rel, "cert": cert, "where": where,
                                "rel_max": max(rel, cur["rel_max"]) if cur else rel}
    else:
        cur["rel_max"] = max(cur["rel_max"], rel)


def diff_summary() -> str:
    """Table of the largest absolute (and relative) difference seen per quantity.

    Returns
    -------
    str
        One line per quantity: largest |checker - certificate|, where it occurred, and the largest
        relative difference seen for that quantity.
    """
    lines = []
    for k in sorted(DIFFS):
        v = DIFFS[k]
        lines.append(f"{k:40s} max abs {v['abs']:.3e} (rel {v['rel']:.2e}) at {v['cert']} {v['where']}; "
                     f"max rel {v['rel_max']:.2e}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# reading files
# ----------------------------------------------------------------------------------------------
def load_json(path) -> dict:
    """Read a JSON file (certificate).

    Parameters
    ----------
    path : str or Path
        File path.

    Returns
    -------
    dict
    """
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def load_yaml(path):
    """Read a YAML file (spec or plant) with a safe loader.

    Parameters
    ----------
    path : str or Path
        File path.

    Returns
    -------
    object
        The document as plain Python data.
    """
    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _YAML_CACHE:  # a plant file is read once per member check otherwise
        from ruamel.yaml import YAML
        y = YAML(typ="safe", pure=True)
        with open(path, encoding="utf-8") as fh:
            _YAML_CACHE[key] = y.load(fh)
    return copy.deepcopy(_YAML_CACHE[key])  # callers may edit what they get


_YAML_CACHE: dict = {}


def sha256_file(path) -> str:
    """sha256 hex digest of a file's bytes.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    str
        64 hex digits.
    """
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def number(x) -> float:
    """A certificate number as a float.

    Parameters
    ----------
    x : float, int, str or None
        ``"inf"``, ``"-inf"``, ``"nan"`` are the non-finite numbers; None (older certificates) is NaN.

    Returns
    -------
    float
    """
    if x is None:
        return math.nan
    if isinstance(x, bool):
        raise TypeError("a boolean is not a number")
    if isinstance(x, str):
        s = x.strip().lower()
        if s in NONFINITE:
            return NONFINITE[s]
        return float(s)
    return float(x)


# ----------------------------------------------------------------------------------------------
# units (own small table)
# ----------------------------------------------------------------------------------------------
UNITS = {
    "m": ("length", 1.0), "mm": ("length", 1e-3), "um": ("length", 1e-6), "µm": ("length", 1e-6),
    "nm": ("length", 1e-9),
    "N": ("force", 1.0), "mN": ("force", 1e-3), "uN": ("force", 1e-6), "µN": ("force", 1e-6),
    "V": ("voltage", 1.0), "mV": ("voltage", 1e-3),
    "s": ("time", 1.0), "ms": ("time", 1e-3), "min": ("time", 60.0),
    "Hz": ("frequency", 1.0), "kHz": ("frequency", 1e3),
    "deg": ("angle", 1.0), "rad": ("angle", 180.0 / math.pi),
    "%": ("ratio", 1.0), "dB": ("gain_db", 1.0),
    "V/s": ("voltage/time", 1.0), "V/ms": ("voltage/time", 1e3),
}
_QTY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S*)\s*$")


def quantity(value, unit: str) -> float:
    """Convert a spec quantity to ``unit``.

    Parameters
    ----------
    value : float, int or str
        A bare number (already in ``unit``) or ``"<number> <unit>"`` such as ``"100 um"``.
    unit : str
        Target unit (``mm``, ``N``, ``s``, ``V``, ``%``, ``deg``, ``dB``, ``V/s``, ...).

    Returns
    -------
    float
        The value in ``unit``.

    Raises
    ------
    ValueError
        Unreadable text, an unknown unit or one of another dimension.
    """
    if isinstance(value, bool):
        raise ValueError(f"expected a quantity in {unit}, found a boolean")
    if isinstance(value, (int, float)):
        return float(value)
    m = _QTY.match(str(value))
    if not m:
        raise ValueError(f"cannot read quantity {value!r}")
    x, u = float(m.group(1)), m.group(2)
    if not u or u == unit:
        return x
    if u not in UNITS or unit not in UNITS:
        raise ValueError(f"unknown unit in {value!r} (want {unit})")
    if UNITS[u][0] != UNITS[unit][0]:
        raise ValueError(f"{value!r} is a {UNITS[u][0]}, a {UNITS[unit][0]} in {unit} is expected")
    return x * UNITS[u][1] / UNITS[unit][1]


# ----------------------------------------------------------------------------------------------
# polynomials and plants
# ----------------------------------------------------------------------------------------------
def _trim(p) -> np.ndarray:
    p = np.atleast_1d(np.asarray(p, float))
    nz = np.flatnonzero(p != 0.0)
    return p[nz[0]:] if nz.size else np.zeros(1)


def normalise_tf(num, den) -> tuple:
    """Leading zeros of num removed, both divided by den's leading coefficient.

    Parameters
    ----------
    num, den : array_like
        Coefficients in descending powers of z.

    Returns
    -------
    num, den : ndarray
    """
    den = _trim(den)
    num = _trim(num)
    return num / den[0], den / den[0]


def dc_gain(num, den) -> float:
    """DC gain of a discrete transfer function.

    Parameters
    ----------
    num, den : array_like
        Coefficients, descending powers of z.

    Returns
    -------
    float
        num(1) / den(1), output unit per V for a plant; inf for a pole at z = 1.
    """
    a, b = float(np.sum(num)), float(np.sum(den))
    if b == 0.0:
        return math.inf if a != 0 else math.nan
    return a / b


@dataclass(frozen=True)
class PlantModel:
    """A discrete SISO plant: num/den in descending powers of z, V in, ``output_unit`` out.

    Attributes
    ----------
    name : str
    num, den : tuple of float
        Normalised (monic den) coefficients.
    Ts : float
        Sample time, s.
    output_unit : str
    band_hz : tuple of float
        Identified band, Hz.
    form : str
        The ``use:`` form it was built from (or ``"recorded"`` for a sampled member).
    file : str or None
    sha256 : str or None
    """

    name: str
    num: tuple
    den: tuple
    Ts: float
    output_unit: str
    band_hz: tuple
    form: str
    file: str | None = None
    sha256: str | None = None

    @property
    def dc_gain(self) -> float:
        return dc_gain(self.num, self.den)

    @property
    def feedthrough(self) -> float:
        n = len(self.den) - 1
        b = np.zeros(n + 1)
        b[n + 1 - len(self.num):] = self.num
        return float(b[0])


_PLANT_CACHE: dict = {}


def _poly_from_roots(roots) -> np.ndarray:
    c = np.array([1.0 + 0j])
    for r in roots:
        c = np.convolve(c, np.array([1.0, -r]))
    return np.real(c)


def _c2d(num, den, Ts: float, method: str):
    import control
    G = control.sample_system(control.tf(list(num), list(den)), Ts, method=method)
    return np.asarray(G.num[0][0], float), np.asarray(G.den[0][0], float)


def build_plant(path) -> PlantModel:
    """Build the discrete model a plant file's ``use:`` names (cached per file content).

    Forms: ``tf`` (discrete num/den at ``sample_time``), ``zpk`` (zeros/poles as strings such as
    ``"1.0277+0.2136j"``, gain = leading numerator coefficient), ``armax`` (B/A with ``nk`` delays),
    ``ct_tf`` (continuous num/den discretised by ``discretization``, default zoh) and
    ``ct_interval_tf`` (the centre of every coefficient box, discretised likewise).

    Parameters
    ----------
    path : str or Path
        Plant YAML file.

    Returns
    -------
    PlantModel
        Normalised discrete model; ``Ts`` in s.

    Raises
    ------
    ValueError
        An unknown or missing form.
    """
    path = Path(path)
    raw = path.read_bytes()
    digest = hashlib.sha256(raw).hexdigest()
    key = (str(path.resolve()), digest)
    if key in _PLANT_CACHE:
        return _PLANT_CACHE[key]
    doc = load_yaml(path)
    Ts = float(doc["sample_time"])
    use = doc["use"]
    pub = doc.get("published", {}) or {}
    if use not in pub:
        raise ValueError(f"plant file {path}: use: {use!r} names no published form")
    f = pub[use]
    method = doc.get("discretization") or "zoh"
    if use == "tf":
        num, den = f["num"], f["den"]
    elif use == "zpk":
        zeros = [complex(str(z).replace(" ", "")) for z in f.get("zeros", []) or []]
        poles = [complex(str(p).replace(" ", "")) for p in f.get("poles", []) or []]
        num = float(f["gain"]) * _poly_from_roots(zeros)
        den = _poly_from_roots(poles)
    elif use == "armax":
        A, B, nk = [float(v) for v in f["A"]], [float(v) for v in f["B"]], int(f.get("nk", 0))
        n = max(len(A) - 1, len(B) - 1 + nk)
        num = [0.0] * nk + B + [0.0] * (n - nk - (len(B) - 1))
        den = A + [0.0] * (n - (len(A) - 1))
    elif use == "ct_tf":
        num, den = _c2d(_trim(f["num"]), _trim(f["den"]), Ts, method)
    elif use == "ct_interval_tf":
        cn = [0.5 * (float(lo) + float(hi)) for lo, hi in f["num"]]
        cd = [0.5 * (float(lo) + float(hi)) for lo, hi in f["den"]]
        num, den = _c2d(_trim(cn), _trim(cd), Ts, method)
    else:
        raise ValueError(f"plant file {path}: the checker does not know the form use: {use!r}")
    den = list(den) + [0.0] * rig.plant_input_delay(doc, Ts)  # input dead time: z^-N on the model
    num, den = normalise_tf(num, den)
    band = tuple(float(v) for v in doc.get("identified_band_hz", [0.0, math.inf]))
    p = PlantModel(doc.get("name", path.stem), tuple(num.tolist()), tuple(den.tolist()), Ts,
                   str(doc.get("output_unit", "")), band, use, str(path), digest)
    _PLANT_CACHE[key] = p
    return p


def observable_form(num, den) -> tuple:
    """Observable canonical realisation of num(z)/den(z).

    Parameters
    ----------
    num, den : array_like
        Proper transfer function, descending powers of z.

    Returns
    -------
    a : list of float
        Denominator coefficients a1..an (monic).
    beta : list of float
        Input column: ``x_i' = -a_i x_1 + x_{i+1} + beta_i u``.
    D : float
        Feedthrough; ``y = x_1 + D u``.
    """
    num, den = normalise_tf(num, den)
    n = len(den) - 1
    if len(num) > n + 1:
        raise ValueError("improper transfer function")
    b = np.zeros(n + 1)
    b[n + 1 - len(num):] = num
    D = float(b[0])
    a = [float(v) for v in den[1:]]
    beta = [float(b[i + 1] - a[i] * D) for i in range(n)]
    return a, beta, D


def observable_matrices(num, den) -> tuple:
    """Observable canonical realisation as arrays.

    Parameters
    ----------
    num, den : array_like
        Proper transfer function, descending powers of z (V -> output unit for a plant).

    Returns
    -------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n,)
    C : ndarray, shape (n,)
    D : float
    """
    a, beta, D = observable_form(num, den)
    n = len(a)
    A = np.zeros((n, n))
    if n:
        A[:, 0] = -np.asarray(a)
        A[:-1, 1:] += np.eye(n - 1)
    B = np.asarray(beta, float)
    C = np.zeros(n)
    if n:
        C[0] = 1.0
    return A, B, C, D


# ----------------------------------------------------------------------------------------------
# spec
# ----------------------------------------------------------------------------------------------
GLOBAL_REQ_KEYS = {"overshoot_max": "%", "undershoot_max": "%", "rise_time_max": "s", "settling_time_max": "s", "settling_band": "%",
                   "zero_steady_state_error": None, "phase_margin_min": "deg", "gain_margin_min": "dB",
                   "tracking_error_max": "out", "commanded_voltage_max": "V", "saturated_time_max": "s",
                   "peak_sensitivity_max": "1", "crossover_max": "Hz"}
GLOBAL_REQ_KEYS.update(loop_peaks.SPEC_KEYS)
SSE_RESOLUTION_PCT = 1e-6       # zero_steady_state_error holds when |1 - T(1)| <= 1e-6 % (its certificate limit)
# loop requirements of the spec: requirement name -> (limit key, kind)
LOOP_REQ_KEYS = {"phase_margin": ("phase_margin_min", "min"), "gain_margin": ("gain_margin_min", "min"),
                 "peak_sensitivity": ("peak_sensitivity_max", "max"), "crossover": ("crossover_max", "max")}
LOOP_REQ_KEYS.update(loop_peaks.LOOP_REQ_KEYS)
SCEN_REQ_KEYS = {"overshoot_max": "%", "undershoot_max": "%", "rise_time_max": "s", "settling_time_max": "s", "tracking_error_max": "out",
                 "commanded_voltage_max": "V", "saturated_time_max": "s", "step_metrics": None}


@dataclass
class StepWindow:
    """A step of a scenario: from ``start`` to ``value`` at sample ``k0``, judged up to ``k1`` (exclusive)."""

    index: int
    k0: int
    k1: int
    start: float
    value: float


@dataclass
class ScenarioSpec:
    """One scenario of a spec, sampled: times s, reference/disturbance/noise in the output unit."""

    name: str
    N: int
    t: list
    r: list
    d: list
    noise: list
    events: list          # (at_s, value, ramp_s) in time order
    windows: list
    limits: dict          # resolved requirement limits (global + overrides), numbers
    step_metrics: bool
    first_event_k: int


@dataclass
class SpecData:
    """What the checker needs of a spec file (limits as numbers in s, %, deg, dB, V, output unit)."""

    path: str
    nominal: str
    plants: list          # names (or paths) of the named plants, nominal first
    u_min: float
    u_max: float
    limits: dict
    scenarios: list
    uncertainty: list
    expect_infeasible: list
    controller: dict
    unknown: list          # requirement keys the checker does not know


def _samples(duration: float, Ts: float) -> int:
    return int(math.floor(duration / Ts + 1e-9)) + 1


def profile(events, t) -> list:
    """Sample a piecewise reference/disturbance profile (README definition).

    Parameters
    ----------
    events : list of (float, float, float)
        ``(at_s, value, ramp_s)`` in time order; value in the output unit.
    t : list of float
        Sample times, s.

    Returns
    -------
    list of float
        The profile at ``t``, starting at 0.
    """
    r = [0.0] * len(t)
    level = 0.0
    for at, value, ramp in sorted(events, key=lambda e: e[0]):
        for k, tk in enumerate(t):
            if tk >= at - 1e-9:
                if ramp > 0:
                    frac = min(max((tk - at) / ramp, 0.0), 1.0)
                    r[k] = level + (value - level) * frac
                else:
                    r[k] = value
        level = value
    return r


def _first_k(t, at: float) -> int:
    for k, tk in enumerate(t):
        if tk >= at - 1e-9:
            return k
    return len(t)


def step_windows(events, t) -> list:
    """The steps of a profile and the samples each is judged on (README definition).

    Parameters
    ----------
    events : list of (float, float, float)
        ``(at_s, value, ramp_s)``; times in s, values in the output unit.
    t : list of float
        Sample times, s.

    Returns
    -------
    list of StepWindow
        Every non-ramp event whose value differs from the previous level: ``k0`` the first sample
        with t >= at - 1e-9, ``k1`` the next event's ``k0`` (exclusive) or N.
    """
    evs = sorted(events, key=lambda e: e[0])
    out = []
    level = 0.0
    for i, (at, value, ramp) in enumerate(evs):
        k0 = _first_k(t, at)
        k1 = _first_k(t, evs[i + 1][0]) if i + 1 < len(evs) else len(t)
        if ramp == 0 and value != level:
            out.append(StepWindow(len(out), k0, k1, level, value))
        level = value
    return out


def read_spec(path, out_unit: str, Ts: float) -> SpecData:
    """Read a spec file: plants, actuator limits, requirement limits, sampled scenarios.

    Parameters
    ----------
    path : str or Path
        Spec YAML file.
    out_unit : str
        The plant's output unit (``mm`` or ``N``): the unit of references and errors.
    Ts : float
        Sample time, s.

    Returns
    -------
    SpecData
    """
    doc = load_yaml(path)
    names = []
    if doc.get("plant") is not None:
        names.append(doc["plant"])
    for nm in doc.get("plants") or []:
        if nm not in names:
            names.append(nm)
    act = doc["actuator"]
    umin, umax = quantity(act["min"], "V"), quantity(act["max"], "V")
    unknown = []

    def conv(key, v, unit):
        if unit is None:
            return v
        if unit == "1":                     # dimensionless (peak_sensitivity_max): a bare number
            return quantity(v, "1")
        return quantity(v, out_unit if unit == "out" else unit)

    req = doc.get("requirements", {}) or {}
    limits = {"settling_band": 5.0, "zero_steady_state_error": False}
    for k, v in req.items():
        if k not in GLOBAL_REQ_KEYS:
            unknown.append(f"requirements.{k}")
            continue
        if v is not None:
            limits[k] = conv(k, v, GLOBAL_REQ_KEYS[k])
    scenarios = []
    for sc in doc["scenarios"]:
        N = _samples(quantity(sc["duration"], "s"), Ts)
        t = [k * Ts for k in range(N)]
        evs = [(quantity(e["at"], "s"), quantity(e["value"], out_unit), quantity(e.get("ramp", 0.0), "s"))
               for e in sc["reference"]]
        evs.sort(key=lambda e: e[0])
        devs = [(quantity(e["at"], "s"), quantity(e["value"], out_unit), quantity(e.get("ramp", 0.0), "s"))
                for e in (sc.get("disturbance") or [])]
        r = profile(evs, t)
        d = profile(devs, t) if devs else [0.0] * N
        std = quantity(sc["noise_std"], out_unit) if sc.get("noise_std") is not None else 0.0
        if std > 0:
            noise = np.random.default_rng(int(sc.get("noise_seed", 0))).normal(0.0, std, N).tolist()
        else:
            noise = [0.0] * N
        lim = {k: v for k, v in limits.items() if k in ("overshoot_max", "undershoot_max", "rise_time_max",
                                                        "settling_time_max",
                                                        "tracking_error_max", "settling_band",
                                                        "commanded_voltage_max", "saturated_time_max")}
        stepm = True
        for k, v in (sc.get("requirements") or {}).items():
            if k not in SCEN_REQ_KEYS:
                unknown.append(f"scenarios[{sc['name']}].requirements.{k}")
                continue
            if k == "step_metrics":
                stepm = bool(v)
            elif v is not None:
                lim[k] = conv(k, v, SCEN_REQ_KEYS[k])
        scenarios.append(ScenarioSpec(sc["name"], N, t, r, d, noise, evs, step_windows(evs, t), lim, stepm,
                                      _first_k(t, min(e[0] for e in evs))))
    return SpecData(str(path), names[0], names, umin, umax, limits, scenarios, list(doc.get("uncertainty") or []),
                    list(doc.get("expect_infeasible") or []), dict(doc.get("controller") or {}), unknown)


def uncertainty_label(u: dict) -> str:
    """The name an uncertainty set of a spec is reported under.

    Parameters
    ----------
    u : dict
        One entry of the spec's ``uncertainty:`` list.

    Returns
    -------
    str
        Its ``name:``, else e.g. ``gain+-20pct`` (amount in %), ``rounding-4digits``, ``interval``,
        prefixed by ``<of>-`` when the set perturbs another plant.
    """
    if u.get("name"):
        return u["name"]
    kind = u["perturb"]
    if kind in ("gain", "pole_radius", "time_constant"):
        what = f"{kind}+-{quantity(u['amount'], '%'):g}pct"
    elif kind == "rounding":
        what = f"rounding-{int(u['digits'])}digits"
    else:
        what = "interval"
    return f"{u['of'] + '-' if u.get('of') else ''}{what}"


# ----------------------------------------------------------------------------------------------
# controller
# ----------------------------------------------------------------------------------------------
@dataclass
class Controller:
    """Controller realisation with inputs (r, y_m) -> u; ``two_input`` False for an error-driven one."""

    A: np.ndarray
    Br: np.ndarray
    By: np.ndarray
    C: np.ndarray
    Dr: float
    Dy: float
    Baw: np.ndarray
    two_input: bool

    @property
    def m(self) -> int:
        return self.A.shape[0]


def controller_from_cert(ss: dict) -> Controller:
    """Rebuild the controller from ``controller.state_space`` of a certificate.

    Parameters
    ----------
    ss : dict
        ``A`` (m x m), ``B`` (m, or m x 2), ``C`` (m), ``D`` (scalar, or [Dr, Dy]), ``anti_windup`` (m).

    Returns
    -------
    Controller
        Error-driven controllers get ``Br = B, By = -B, Dr = D, Dy = -D``.
    """
    B = ss["B"]
    m = len(B)
    A = np.asarray(ss["A"], float).reshape(m, m)
    C = np.asarray(ss["C"], float).reshape(m)
    aw = np.asarray(ss.get("anti_windup") or [0.0] * m, float).reshape(m)
    D = ss["D"]
    two = m > 0 and isinstance(B[0], (list, tuple))
    if not two and isinstance(D, (list, tuple)):
        two = len(D) == 2
    if two:
        Bm = np.asarray(B, float).reshape(m, 2)
        Dr, Dy = (float(D[0]), float(D[1]))
        return Controller(A, Bm[:, 0].copy(), Bm[:, 1].copy(), C, Dr, Dy, aw, True)
    b = np.asarray(B, float).reshape(m)
    d = float(D[0] if isinstance(D, (list, tuple)) else D)
    return Controller(A, b, -b, C, d, -d, aw, False)


def freq_grid(Ts: float, n: int = 3000, f_min: float = 1e-4) -> np.ndarray:
    """Frequency grid for transfer-function comparisons.

    Parameters
    ----------
    Ts : float
        Sample time, s.
    n : int
        Points of the logarithmic and of the linear part each.
    f_min : float
        Lowest frequency, Hz.

    Returns
    -------
    ndarray
        Sorted frequencies in [f_min, 1/(2 Ts)], Hz.
    """
    nyq = 0.5 / Ts
    f = np.unique(np.concatenate([np.logspace(math.log10(f_min), math.log10(nyq), n),
                                  np.linspace(nyq / n, nyq, n)]))
    return f[(f > 0) & (f <= nyq)]


def ss_response(A, B, C, D, z) -> np.ndarray:
    """Frequency response of a SISO state-space model.

    Parameters
    ----------
    A, B, C, D : array_like
        Discrete model (m x m, m, m, scalar).
    z : array_like of complex
        Points, e.g. exp(j 2 pi f Ts).

    Returns
    -------
    ndarray of complex
        C (zI - A)^-1 B + D at ``z``.
    """
    A = np.asarray(A, float)
    m = A.shape[0]
    z = np.asarray(z, complex)
    if m == 0:
        return np.full(z.shape, complex(D))
    M = z[:, None, None] * np.eye(m)[None] - A[None]
    X = np.linalg.solve(M, np.broadcast_to(np.asarray(B, complex).reshape(1, m, 1), (z.size, m, 1)))
    return (X[:, :, 0] @ np.asarray(C, complex)) + D


def feedback_response(ctrl: Controller, z) -> np.ndarray:
    """C(z) of the feedback path of a controller realisation.

    Parameters
    ----------
    ctrl : Controller
    z : array_like of complex

    Returns
    -------
    ndarray of complex
        e -> u for an error-driven controller, -(y_m -> u) for a two-input one (V per output unit).
    """
    return -ss_response(ctrl.A, ctrl.By, ctrl.C, ctrl.Dy, z)


def polyresp(num, den, z) -> np.ndarray:
    """Value of a rational function.

    Parameters
    ----------
    num, den : array_like
        Coefficients, descending powers of z.
    z : array_like of complex

    Returns
    -------
    ndarray of complex
        num(z) / den(z).
    """
    with np.errstate(all="ignore"):
        return np.polyval(np.asarray(num, float), z) / np.polyval(np.asarray(den, float), z)


# ----------------------------------------------------------------------------------------------
# closed-loop simulation (plain loop, generated straight-line code per loop)
# ----------------------------------------------------------------------------------------------
def _lit(x: float) -> str:
    x = float(x)
    if math.isinf(x):
        return "INF" if x > 0 else "(-INF)"
    return f"({x!r})"


def _sum_code(terms) -> str:
    parts = [f"{_lit(c)}*{v}" for c, v in terms if c != 0.0]
    return " + ".join(parts) if parts else "0.0"


_SIM_CACHE: dict = {}


def simulate_loop(plant: PlantModel, ctrl: Controller, r, d, noise, u_min: float, u_max: float,
                  plant_ss=None) -> tuple:
    """Simulate the closed loop sample by sample with true saturation (README definition).

    Per sample k: ``y0 = Cp x``; ``v = Cc xc + Dr r_k + Dy (y0 + d_k + n_k)``; the applied voltage
    solves ``u = sat(v + Dy Dp u)`` (unique for ``1 - Dy Dp > 0``: the map ``u -> sat(v + g u)``
    with ``g = Dy Dp < 1`` has the fixed point ``sat(v / (1 - g))``, since ``u = umax`` is a fixed
    point iff ``v + g umax >= umax`` iff ``v / (1 - g) >= umax``, likewise for ``umin``, and inside
    the limits the fixed point is ``v / (1 - g)``); ``u_cmd = v + Dy Dp u``; ``y_k = y0 + Dp u + d_k``;
    ``y_m = y_k + n_k``; ``xc' = Ac xc + Br r_k + By y_m + Baw (u - u_cmd)``; ``x' = Ap x + Bp u``.

    Parameters
    ----------
    plant : PlantModel
        Discrete plant (V -> output unit); realised in observable canonical form unless ``plant_ss``.
    ctrl : Controller
        Controller realisation (inputs r, y_m, output unit -> V).
    r, d, noise : sequence of float
        Reference, output disturbance and measurement noise per sample, output unit.
    u_min, u_max : float
        Actuator limits, V.
    plant_ss : tuple of ndarray, optional
        (Ap, Bp, Cp, Dp) of another realisation of the plant.

    Returns
    -------
    y, u, u_cmd : list of float
        Noise-free output (output unit), applied and commanded voltage (V).
    """
    Ap, Bp, Cp, Dp = plant_ss if plant_ss is not None else observable_matrices(plant.num, plant.den)
    Ap, Bp, Cp = np.atleast_2d(np.asarray(Ap, float)), np.asarray(Bp, float).ravel(), np.asarray(Cp, float).ravel()
    if Bp.size == 0:
        Ap = np.zeros((0, 0))
    g = ctrl.Dy * Dp
    if not 1.0 - g > 0.0:
        raise ValueError(f"ill-posed loop: 1 - Dy*Dp = {1.0 - g} <= 0")
    has_d = any(v != 0.0 for v in d)
    has_w = any(v != 0.0 for v in noise)
    key = (Ap.tobytes(), Bp.tobytes(), Cp.tobytes(), float(Dp), ctrl.A.tobytes(), ctrl.Br.tobytes(),
           ctrl.By.tobytes(), ctrl.C.tobytes(), ctrl.Dr, ctrl.Dy, ctrl.Baw.tobytes(), u_min, u_max, has_d, has_w)
    fn = _SIM_CACHE.get(key)
    if fn is None:
        if len(_SIM_CACHE) > 500:
            _SIM_CACHE.clear()
        fn = _SIM_CACHE[key] = _build_sim(Ap, Bp, Cp, float(Dp), ctrl, u_min, u_max, has_d, has_w)
    return fn(list(r), list(d), list(noise))


def _build_sim(Ap, Bp, Cp, Dp, ctrl: Controller, u_min, u_max, has_d, has_w):
    n, m = Bp.size, ctrl.m
    g = ctrl.Dy * Dp
    L = ["def sim(r, d, w):"]
    L.append("    lo = " + _lit(u_min) + "; hi = " + _lit(u_max))
    for i in range(n):
        L.append(f"    x{i} = 0.0")
    for i in range(m):
        L.append(f"    c{i} = 0.0")
    L.append("    Y = []; U = []; UC = []")
    L.append("    ya = Y.append; ua = U.append; uca = UC.append")
    L.append("    for k in range(len(r)):")
    L.append("        rk = r[k]")
    L.append("        dk = d[k]" if has_d else "        dk = 0.0")
    L.append("        wk = w[k]" if has_w else "        wk = 0.0")
    L.append(f"        y0 = {_sum_code([(Cp[i], f'x{i}') for i in range(n)])}")
    yin = "(y0 + dk + wk)" if (has_d or has_w) else "y0"
    L.append(f"        v = {_sum_code([(ctrl.C[i], f'c{i}') for i in range(m)])} + {_lit(ctrl.Dr)}*rk"
             f" + {_lit(ctrl.Dy)}*{yin}")
    L.append(f"        u = v / {_lit(1.0 - g)}" if g != 0.0 else "        u = v")
    L.append("        if u > hi: u = hi")
    L.append("        elif u < lo: u = lo")
    L.append(f"        uc = v + {_lit(g)}*u" if g != 0.0 else "        uc = v")
    L.append(f"        y = y0 + {_lit(Dp)}*u + dk" if Dp != 0.0 else "        y = y0 + dk")
    L.append("        ym = y + wk")
    L.append("        e = u - uc")
    for i in range(m):
        terms = [(ctrl.A[i, j], f"c{j}") for j in range(m)] + [(ctrl.Br[i], "rk"), (ctrl.By[i], "ym"),
                                                                (ctrl.Baw[i], "e")]
        L.append(f"        n{i} = {_sum_code(terms)}")
    for i in range(n):
        L.append(f"        p{i} = {_sum_code([(Ap[i, j], f'x{j}') for j in range(n)] + [(Bp[i], 'u')])}")
    for i in range(m):
        L.append(f"        c{i} = n{i}")
    for i in range(n):
        L.append(f"        x{i} = p{i}")
    L.append("        ya(y); ua(u); uca(uc)")
    L.append("    return Y, U, UC")
    ns = {"INF": math.inf}
    exec(compile("\n".join(L), "<checker-sim>", "exec"), ns)  # noqa: S102 - generated from numbers only
    return ns["sim"]


def controllable_matrices(num, den) -> tuple:
    """Controllable canonical realisation (the transpose of the observable one).

    Parameters
    ----------
    num, den : array_like
        Proper transfer function, descending powers of z.

    Returns
    -------
    A, B, C : ndarray
    D : float
    """
    A, B, C, D = observable_matrices(num, den)
    return A.T.copy(), C.copy(), B.copy(), D


def _scaled(A, B, C, factors):
    T = np.asarray(factors, float)
    return (A * T[:, None]) / T[None, :], B * T, C / T


def rounding_ensemble(plant: PlantModel, ctrl: Controller, sc, u_min: float, u_max: float) -> list:
    """Equally exact evaluations of one scenario that differ only in rounding (diagnostic).

    No longer used by :func:`check_certificate` (every scenario is compared at the tight tolerance);
    kept for callers that study a loop's sensitivity to rounding.

    Members: the plant in controllable canonical form; the plant's observable form and the
    controller under diagonal similarity transforms (non-power-of-two factors, so the rounding
    differs); the reference scaled by 1 + k eps and 1 - k eps/2, k = 1..10.  In exact arithmetic all
    give (nearly) the same trajectory; their spread measures how much the scenario's numbers depend on
    rounding.  An independent evaluation (the certificate's) falls outside the range of M such
    members with probability about 2/(M+1) (~8 % for 24); widening the range by its own width on
    either side makes a rounding-only difference very unlikely to be flagged.

    Returns
    -------
    list of (y, u, u_cmd)
    """
    out = []
    n = len(plant.den) - 1
    Ao, Bo, Co, Do = observable_matrices(plant.num, plant.den)
    out.append(simulate_loop(plant, ctrl, sc.r, sc.d, sc.noise, u_min, u_max,
                             plant_ss=controllable_matrices(plant.num, plant.den)))
    if n:
        As, Bs, Cs = _scaled(Ao, Bo, Co, [0.7 ** i for i in range(n)])
        out.append(simulate_loop(plant, ctrl, sc.r, sc.d, sc.noise, u_min, u_max, plant_ss=(As, Bs, Cs, Do)))
    if ctrl.m:
        T = np.array([1.1 ** i for i in range(ctrl.m)])
        A2, Br2, C2 = _scaled(ctrl.A, ctrl.Br, ctrl.C, T)
        c2 = Controller(A2, Br2, ctrl.By * T, C2, ctrl.Dr, ctrl.Dy, ctrl.Baw * T, ctrl.two_input)
        out.append(simulate_loop(plant, c2, sc.r, sc.d, sc.noise, u_min, u_max))
    for k in range(1, 11):
        for f in (1 + k * 2.0 ** -52, 1 - k * 2.0 ** -53):
            out.append(simulate_loop(plant, ctrl, [v * f for v in sc.r], sc.d, sc.noise, u_min, u_max))
    return out


def closed_loop_matrices(plant: PlantModel, ctrl: Controller) -> tuple:
    """Linear (unsaturated) closed loop from r to y; states [plant x; controller xc].

    With ``g = Dy Dp``: ``u = (Cc xc + Dr r + Dy Cp x) / (1 - g)``, ``y = Cp x + Dp u``.

    Returns
    -------
    A, B, C, D : ndarray
        ``x' = A x + B r``, ``y = C x + D r``.
    """
    Ap, Bp, Cp, Dp = observable_matrices(plant.num, plant.den)
    n, m = Ap.shape[0], ctrl.m
    s = 1.0 / (1.0 - ctrl.Dy * Dp)
    Kx = ctrl.Dy * Cp * s            # u from x
    Kc = ctrl.C * s                  # u from xc
    Kr = ctrl.Dr * s                 # u from r
    Cy_x = Cp + Dp * Kx
    Cy_c = Dp * Kc
    A = np.zeros((n + m, n + m))
    A[:n, :n] = Ap + np.outer(Bp, Kx)
    A[:n, n:] = np.outer(Bp, Kc)
    A[n:, :n] = np.outer(ctrl.By, Cy_x)
    A[n:, n:] = ctrl.A + np.outer(ctrl.By, Cy_c)
    B = np.concatenate([Bp * Kr, ctrl.Br + ctrl.By * Dp * Kr])
    C = np.concatenate([Cy_x, Cy_c])
    D = Dp * Kr
    return A, B, C, float(D)


# ----------------------------------------------------------------------------------------------
# step metrics (README definitions)
# ----------------------------------------------------------------------------------------------
def step_metrics(tau, y, start: float, value: float, band_pct: float) -> dict:
    """Metrics of one step window.

    Parameters
    ----------
    tau : sequence of float
        Time from the step, s (the window includes the sample before the step, at tau = -Ts).
    y : sequence of float
        Output over the window, output unit.
    start, value : float
        Level before the step and commanded value, output unit.
    band_pct : float
        Settling band, % of |step size|.

    Returns
    -------
    dict
        ``overshoot_pct`` (%), ``rise_time_s``, ``settling_time_s``, ``peak_time_s`` (s),
        ``undershoot_pct``, ``steady_state_error_pct`` (%), ``final_value`` (output unit),
        ``window_s`` (s), and ``_t10``, ``_t90``, ``_ts_k`` (crossing details for tolerances).
    """
    S = value - start
    e = [yy - start for yy in y]
    if S < 0:
        S = -S
        e = [-v for v in e]
    nwin = len(e)
    emax = max(e)
    kp = e.index(emax)
    out = {"overshoot_pct": max(0.0, (emax - S) / S) * 100.0, "peak_time_s": tau[kp],
           "undershoot_pct": max(0.0, -min(e)) / S * 100.0, "final_value": y[-1],
           "steady_state_error_pct": (S - e[-1]) / S * 100.0, "window_s": tau[-1]}
    lo_l, hi_l = 0.1 * S, 0.9 * S
    a = next((i for i, v in enumerate(e) if v >= lo_l), None)
    b = next((i for i, v in enumerate(e) if v >= hi_l), None)
    rise = math.inf
    t10 = t90 = None
    if a is not None and b is not None and a > 0:
        t10 = tau[a - 1] + (lo_l - e[a - 1]) / (e[a] - e[a - 1]) * (tau[a] - tau[a - 1])
        t90 = tau[b - 1] + (hi_l - e[b - 1]) / (e[b] - e[b - 1]) * (tau[b] - tau[b - 1])
        rise = t90 - t10
    out["rise_time_s"] = rise
    tolb = band_pct / 100.0 * S
    k = None
    for i in range(nwin - 1, -1, -1):
        if abs(e[i] - S) > tolb:
            k = i
            break
    if k is None:
        ts = 0.0
    elif k == nwin - 1:
        ts = math.inf
    else:
        if e[k] > S:
            alpha = (e[k] - (1 + band_pct / 100.0) * S) / (e[k] - e[k + 1])
        else:
            alpha = ((1 - band_pct / 100.0) * S - e[k]) / (e[k + 1] - e[k])
        ts = max(tau[k] + alpha * (tau[k + 1] - tau[k]), 0.0)
    out["settling_time_s"] = ts
    out["_a"], out["_b"], out["_ts_k"], out["_S"], out["_e"] = a, b, k, S, e
    return out


# ----------------------------------------------------------------------------------------------
# frequency domain
# ----------------------------------------------------------------------------------------------
def _closed_loop_roots(numL, denL) -> np.ndarray:
    """Roots of denL + numL: the closed-loop poles of the loop L = numL/denL (negative feedback)."""
    numL, denL = np.asarray(numL, float), np.asarray(denL, float)
    n = max(len(numL), len(denL))
    a = np.zeros(n)
    a[n - len(denL):] += denL
    a[n - len(numL):] += numL
    a = _trim(a)
    return np.roots(a) if len(a) > 1 else np.zeros(0, complex)


def _dense_grid(Ts: float, numL, denL, f_min: float, extra_roots=()) -> np.ndarray:
    """Log + linear grid on [f_min, Nyquist], thickened around every pole/zero of L (and every root of
    ``extra_roots``, e.g. the closed-loop poles, where |1/(1 + L)| peaks) within 0.3 of the unit circle."""
    nyq = 0.5 / Ts
    parts = [np.logspace(math.log10(f_min), math.log10(nyq), 20000), np.linspace(nyq / 20000, nyq, 20000), [nyq]]
    for root in list(np.roots(numL)) + list(np.roots(denL)) + list(extra_roots):
        if root == 0 or not np.isfinite(root):
            continue
        fr = abs(np.angle(root)) / (2 * math.pi * Ts)
        bw = max(abs(1.0 - abs(root)) / (2 * math.pi * Ts), 1e-6)
        if abs(1.0 - abs(root)) < 0.3:
            parts.append(fr + bw * np.linspace(-25, 25, 1001))
    f = np.unique(np.concatenate(parts))
    return f[(f >= f_min) & (f <= nyq)]


def _pm_deg(L: complex) -> float:
    return float(np.remainder(np.degrees(np.angle(L)), 360.0) - 180.0)


# grid local maxima refined per loop (|L| for touches of 1, |S| for Ms): the largest ones
_REFINE_PEAKS = 12


def _local_maxima(v: np.ndarray) -> np.ndarray:
    """Indices of the grid's local maxima of v (endpoints included), largest first."""
    n = v.size
    if n == 0:
        return np.zeros(0, int)
    if n == 1:
        return np.zeros(1, int)
    left = np.concatenate([[True], v[1:] >= v[:-1]])
    right = np.concatenate([v[:-1] >= v[1:], [True]])
    idx = np.flatnonzero(left & right)
    return idx[np.argsort(-v[idx], kind="stable")]


def loop_margins(numL, denL, Ts: float, band_hz=(0.0, math.inf), f_min: float = 1e-6, parts=None) -> dict:
    """Every gain and phase crossover of L(z) = numL/denL on (f_min, Nyquist], Ms and the top of |L| >= 1.

    Crossovers are sign changes of log|L| (gain) and of Im L with Re L < 0 (phase) on a dense grid
    (log + linear + thickened around every pole/zero of L and every closed-loop pole within 0.3 of
    the unit circle), each refined by Brent's method.  A narrow excursion of |L| above 1 between two
    grid points (a local maximum of |L| on the grid below 1 whose bounded maximisation between its
    grid neighbours reaches >= 1) contributes its two crossovers as well.  Phase margin at a
    crossover: ``remainder(angle L in deg, 360) - 180``; the loop's phase margin is the crossover
    value of smallest magnitude; gain margin ``-20 log10 |L|`` dB at each phase crossover (z = -1
    counts when L(-1) < 0).

    Peak sensitivity (README: ``peak_sensitivity_max``): ``Ms = max |1/(1 + L(e^{j 2 pi f Ts}))|``
    over (0, Nyquist]: the grid's largest local maxima, each refined by a bounded scalar
    maximisation (scipy, xatol 1e-12 Hz) between its grid neighbours; Nyquist itself is a grid point.

    Top of the loop gain (README: ``crossover_max``): ``loop_gain_top_hz``, the highest frequency in
    (0, Nyquist] at which |L| >= 1: the Nyquist frequency when |L(-1)| >= 1 (a pole of L at z = -1
    included), else the last gain crossover, else 0 (|L| < 1 everywhere searched).

    Parameters
    ----------
    numL, denL : array_like
        Loop transfer function, descending powers of z.
    Ts : float
        Sample time, s.
    band_hz : tuple of float
        Identified band, Hz (for ``in_band``).
    f_min : float
        Lowest frequency searched, Hz.
    parts : sequence of (num, den), optional
        Factors whose product is L (the controller's C and the plant's G): L is then evaluated as the
        product of their values, numL/denL only placing the grid.  The expanded product of two
        polynomials with roots clustered near z = 1 is conditioned like the product of their
        conditions (ipmc1-force's LQR at its crossover: 3.5e9, against 1.1e5 and 3.2e4 for C and G), so
        evaluated in double it gives |L| to ~4e-8 and the phase margin to ~2e-6 deg, above the 1e-6 deg
        at which margins are compared; factor by factor, to ~1e-11.

    Returns
    -------
    dict
        ``crossovers`` (list of dict hz/phase_margin_deg/in_band), ``phase_crossovers`` (hz /
        gain_margin_db), ``phase_margin_deg``, ``gain_crossover_hz``, ``min_abs_phase_margin_deg``
        (deg, inf without crossover), ``gain_margin_db``, ``phase_crossover_hz``,
        ``out_of_band_crossovers``, ``peak_sensitivity`` (Ms), ``peak_sensitivity_hz``,
        ``loop_gain_top_hz`` (Hz), ``loop_gain_nyquist`` (|L(-1)|), ``loop_gain_peak_below_one``
        (the largest local maximum of |L| above the last crossover, < 1; 0 without one: how close
        the loop comes to another crossover).
    """
    numL = np.asarray(numL, float)
    denL = np.asarray(denL, float)
    parts = None if parts is None else tuple((np.asarray(n_, float), np.asarray(d_, float)) for n_, d_ in parts)
    key = (numL.tobytes(), denL.tobytes(), float(Ts), tuple(float(b) for b in band_hz), float(f_min),
           None if parts is None else tuple((n_.tobytes(), d_.tobytes()) for n_, d_ in parts))
    hit = _MARGIN_CACHE.get(key)
    if hit is None:
        if len(_MARGIN_CACHE) > 4000:
            _MARGIN_CACHE.clear()
        hit = _MARGIN_CACHE[key] = _loop_margins(numL, denL, Ts, band_hz, f_min, parts)
    return copy.deepcopy(hit)


_MARGIN_CACHE: dict = {}     # loop_margins is a pure function of its arguments: cached per process


def _parts_resp(parts, z) -> np.ndarray:
    """The product of the factors' values num_i(z) / den_i(z)."""
    out = np.ones(np.shape(z), complex)
    for n_, d_ in parts:
        out = out * polyresp(n_, d_, z)
    return out


def _loop_margins(numL: np.ndarray, denL: np.ndarray, Ts: float, band_hz, f_min: float, parts=None) -> dict:
    from scipy.optimize import brentq, minimize_scalar
    nyq = 0.5 / Ts
    parts = ((numL, denL),) if parts is None else parts
    f = _dense_grid(Ts, numL, denL, f_min, extra_roots=_closed_loop_roots(numL, denL))
    z = np.exp(2j * math.pi * f * Ts)
    z[f == nyq] = -1.0 + 0j
    L = _parts_resp(parts, z)

    coefs = [([float(v) for v in np.atleast_1d(n_)], [float(v) for v in np.atleast_1d(d_)]) for n_, d_ in parts]

    def Lf(x):
        # one point, by Horner in plain Python (the root finders call this thousands of times per loop; numpy on
        # a 1-element array costs ~10x more); a zero denominator goes the array way (its inf/nan conventions)
        zz = -1.0 + 0j if x >= nyq else cmath.exp(2j * math.pi * x * Ts)
        out = 1.0 + 0j
        for nc, dc in coefs:
            a = b = 0j
            for v in nc:
                a = a * zz + v
            for v in dc:
                b = b * zz + v
            if b == 0:
                return complex(_parts_resp(parts, np.array([zz]))[0])
            out *= a / b
        return out

    def logabs(x):
        a = abs(Lf(x))
        return math.log(a) if a > 0.0 else -745.0      # a zero of L on the circle: log of the smallest double

    lm = np.log(np.abs(L))
    ok = np.isfinite(lm)
    roots = []
    for i in np.nonzero(ok[:-1] & ok[1:] & (np.sign(lm[:-1]) != np.sign(lm[1:])))[0]:
        if lm[i] == 0.0:
            roots.append(float(f[i]))
        elif lm[i + 1] == 0.0:
            continue
        else:
            roots.append(brentq(logabs, f[i], f[i + 1], xtol=1e-14 * f[i], rtol=1e-15, maxiter=500))
    if ok[-1] and lm[-1] == 0.0:
        roots.append(float(f[-1]))
    # narrow excursions above 1 between grid points: refine every grid maximum of |L| below 1
    cand = _local_maxima(np.where(ok, lm, -np.inf))
    cand = cand[ok[cand] & (lm[cand] < 0.0) & (cand > 0) & (cand < f.size - 1)]
    for i in cand[:_REFINE_PEAKS]:
        lo_, hi_ = float(f[i - 1]), float(f[i + 1])
        o = minimize_scalar(lambda x: -logabs(x), bounds=(lo_, hi_), method="bounded", options={"xatol": 1e-12})
        fpk, lpk = float(o.x), -float(o.fun)
        if lm[i] > lpk:
            fpk, lpk = float(f[i]), float(lm[i])
        if lpk >= 0.0:
            if lpk == 0.0:
                roots.append(fpk)
            else:
                roots.append(brentq(logabs, lo_, fpk, xtol=1e-14 * lo_, rtol=1e-15, maxiter=500))
                roots.append(brentq(logabs, fpk, hi_, xtol=1e-14 * fpk, rtol=1e-15, maxiter=500))
    roots = sorted(set(roots))
    xo = [{"hz": float(fc), "phase_margin_deg": _pm_deg(Lf(fc)), "in_band": bool(band_hz[0] <= fc <= band_hz[1])}
          for fc in roots]
    im = np.imag(L)
    okp = np.isfinite(im)
    px = []
    for i in np.nonzero(okp[:-1] & okp[1:] & (np.sign(im[:-1]) != np.sign(im[1:])))[0]:
        if f[i + 1] >= nyq * (1 - 1e-12):
            continue  # the sign of Im L at z = -1 is rounding; Nyquist handled below
        fp = float(f[i]) if im[i] == 0 else brentq(lambda x: Lf(x).imag, f[i], f[i + 1], xtol=1e-14 * f[i],
                                                   rtol=1e-15, maxiter=500)
        Lp = Lf(fp)
        if Lp.real < 0:
            px.append({"hz": float(fp), "gain_margin_db": float(-20 * math.log10(abs(Lp)))})
    Ln = complex(_parts_resp(parts, np.array([-1.0 + 0j]))[0])
    den_m1 = abs(float(np.polyval(denL, -1.0)))
    pole_at_nyquist = den_m1 <= 1e-12 * float(np.sum(np.abs(denL)))   # e.g. a Tustin derivative's z = -1
    if np.isfinite(Ln) and Ln.real < 0 and not pole_at_nyquist:
        px.append({"hz": float(nyq), "gain_margin_db": float(-20 * math.log10(abs(Ln)))})
    res = {"crossovers": xo, "phase_crossovers": px, "phase_margin_deg": None, "gain_crossover_hz": None,
           "gain_margin_db": None, "phase_crossover_hz": None,
           "min_abs_phase_margin_deg": min((abs(c["phase_margin_deg"]) for c in xo), default=math.inf),
           "out_of_band_crossovers": sum(1 for c in xo if not c["in_band"])}
    if xo:
        c = min(xo, key=lambda c: abs(c["phase_margin_deg"]))
        res["phase_margin_deg"], res["gain_crossover_hz"] = c["phase_margin_deg"], c["hz"]
    if px:
        p = min(px, key=lambda p: abs(p["gain_margin_db"]))
        res["gain_margin_db"], res["phase_crossover_hz"] = p["gain_margin_db"], p["hz"]
    # ---- top of |L| >= 1
    an = math.inf if pole_at_nyquist or not np.isfinite(Ln) else abs(Ln)
    if an >= 1.0:
        top = float(nyq)
    elif xo:
        top = max(c["hz"] for c in xo)
    else:
        top = 0.0
    res["loop_gain_top_hz"], res["loop_gain_nyquist"] = top, an
    # closest approach to a further crossover: the largest interior grid maximum of |L| above the top
    # (or |L(-1)| when |L| rises towards Nyquist); the descending flank after the top is no maximum
    peaks = [float(np.exp(lm[i])) for i in _local_maxima(np.where(ok, lm, -np.inf)) if ok[i] and i > 0 and f[i] > top]
    res["loop_gain_peak_below_one"] = max(peaks) if peaks and an < 1.0 else 0.0
    # ---- peak sensitivity
    with np.errstate(all="ignore"):
        S = np.abs(1.0 / (1.0 + L))
    S[~np.isfinite(S)] = 0.0          # L infinite (a pole of L on the circle): S = 0 there

    def Sf(x):
        with np.errstate(all="ignore"):
            v = abs(1.0 / (1.0 + Lf(x)))
        return v if math.isfinite(v) else 0.0
    k = int(np.argmax(S))
    ms, msf = float(S[k]), float(f[k])
    for i in _local_maxima(S)[:_REFINE_PEAKS]:
        lo_, hi_ = f[max(i - 1, 0)], f[min(i + 1, len(f) - 1)]
        if hi_ > lo_:
            o = minimize_scalar(lambda x: -Sf(x), bounds=(lo_, hi_), method="bounded", options={"xatol": 1e-12})
            if -o.fun > ms:
                ms, msf = float(-o.fun), float(o.x)
    res["peak_sensitivity"], res["peak_sensitivity_hz"] = ms, msf
    return res


# ----------------------------------------------------------------------------------------------
# MPC law (the contract of controller["law"])
# ----------------------------------------------------------------------------------------------
class MPCLaw:
    """The QP law a certificate's ``controller.law`` describes (see the module's MPC notes).

    Cost over U = (u_0..u_{N-1}) from x_0 = xf[:n]:
    ``sum_{k=1}^{N-1} (x_k - x_s)' Q (x_k - x_s) + (x_N - x_s)' P (x_N - x_s)
    + rho sum_k (u_k - u_s)^2 + sigma sum_k (u_k - u_{k-1})^2`` with ``u_{-1} = u_prev``;
    bounds ``u_min <= u_k <= u_max`` and, if given, ``|u_k - u_{k-1}| <= slew Ts``.

    Condensed: ``X = Phi x0 + Gam U``; ``J = U' Ht U + 2 g' U + const`` with
    ``Ht = Gam' W Gam + rho I + sigma D' D`` and ``g = Gam' W (Phi x0 - 1 (x) x_s) - rho u_s 1
    - sigma u_prev e_1``; the unconstrained minimiser is ``-Ht^-1 g``, affine in (x0, s, u_prev)
    where ``s = r - d_hat`` and (x_s, u_s) = s (tx, tu).

    Parameters
    ----------
    law : dict
        ``controller["law"]`` of a certificate.
    Ts : float
        Sample time, s.
    """

    def __init__(self, law: dict, Ts: float):
        self.A = np.atleast_2d(np.asarray(law["A"], float))
        n = self.n = self.A.shape[0]
        self.B = np.asarray(law["B"], float).reshape(n)
        self.C = np.asarray(law["C"], float).reshape(n)
        self.Q = np.asarray(law["Q"], float).reshape(n, n)
        self.P = np.asarray(law["P"], float).reshape(n, n)
        self.rho, self.sigma = float(law["rho"]), float(law["sigma"])
        N = self.N = int(law["horizon"])
        self.umin, self.umax = float(law["u_min"]), float(law["u_max"])
        sl = law.get("slew_max_V_per_s")
        self.slew = None if sl is None else float(number(sl))
        self.Ts = Ts
        ob = law["observer"]
        self.Aa = np.asarray(ob["A"], float).reshape(n + 1, n + 1)
        self.Ba = np.asarray(ob["B"], float).reshape(n + 1)
        self.Ca = np.asarray(ob["C"], float).reshape(n + 1)
        self.M = np.asarray(ob["M"], float).reshape(n + 1)
        self.solver = dict(law.get("solver") or {})
        # steady-state target: [I - A, -B; C, 0] [x_s; u_s] = [0; 1] * s
        T = np.zeros((n + 1, n + 1))
        T[:n, :n] = np.eye(n) - self.A
        T[:n, n] = -self.B
        T[n, :n] = self.C
        rhs = np.zeros(n + 1)
        rhs[n] = 1.0
        t = np.linalg.solve(T, rhs)
        self.tx, self.tu = t[:n], float(t[n])
        # condensed prediction
        Phi = np.zeros((N * n, n))
        Gam = np.zeros((N * n, N))
        Ak = np.eye(n)
        AkB = [self.B.copy()]
        for k in range(N):
            Ak = self.A @ Ak
            Phi[k * n:(k + 1) * n] = Ak
            if k:
                AkB.append(self.A @ AkB[-1])
        for k in range(N):
            for j in range(k + 1):
                Gam[k * n:(k + 1) * n, j] = AkB[k - j]
        W = np.zeros((N * n, N * n))
        for k in range(N - 1):
            W[k * n:(k + 1) * n, k * n:(k + 1) * n] = self.Q
        W[(N - 1) * n:, (N - 1) * n:] = self.P
        Dm = np.eye(N) - np.eye(N, k=-1)
        Ht = Gam.T @ W @ Gam + self.rho * np.eye(N) + self.sigma * Dm.T @ Dm
        self.Ht = 0.5 * (Ht + Ht.T)
        self.Dm = Dm
        Hinv = np.linalg.inv(self.Ht)
        GW = Gam.T @ W
        Ist = np.tile(np.eye(n), (N, 1))
        self.Kx = -Hinv @ (GW @ Phi)
        self.Ks = Hinv @ (GW @ Ist @ self.tx + self.rho * self.tu * np.ones(N))
        e1 = np.zeros(N)
        e1[0] = 1.0
        self.Kp = self.sigma * (Hinv @ e1)
        self.GWPhi, self.GWI = GW @ Phi, GW @ Ist
        self.Hj = 2.0 * self.Ht          # Hessian of J (the QP's P matrix when J is minimised as is)
        ev = np.linalg.eigvalsh(self.Ht)
        self.cond = float(ev[-1] / ev[0]) if ev[0] > 0 else math.inf
        self.Kx_abs, self.Ks_abs, self.Kp_abs = np.abs(self.Kx), np.abs(self.Ks), np.abs(self.Kp)
        self._cvx = None
        self._l1 = None  # the replay's impulse-response l1 norms (_replay_l1), once per law

    # --- pieces of one sample
    def filter(self, xa: np.ndarray, ym: float) -> np.ndarray:
        """Current-form estimate ``xf = xa + M (y_m - C_a xa)``."""
        return xa + self.M * (ym - float(self.Ca @ xa))

    def advance(self, xf: np.ndarray, u: float) -> np.ndarray:
        """Predicted augmented state ``xa_next = A_a xf + B_a u``."""
        return self.Aa @ xf + self.Ba * u

    def gradient_term(self, x0, s: float, u_prev: float) -> np.ndarray:
        """g of the condensed cost (so that grad J = 2 (Ht U + g))."""
        xs = self.tx * s
        us = self.tu * s
        g = self.GWPhi @ x0 - self.GWI @ xs - self.rho * us * np.ones(self.N)
        g[0] -= self.sigma * u_prev
        return g

    def unconstrained(self, x0, s: float, u_prev: float) -> np.ndarray:
        """Unconstrained minimiser U of the cost, V."""
        return self.Kx @ x0 + self.Ks * s + self.Kp * u_prev

    def violation(self, U: np.ndarray, u_prev: float) -> float:
        """Largest bound violation of a plan, V (<= 0: feasible)."""
        # ndarray methods, not np.max/np.min: the same values without numpy's dispatch, at every sample of a replay
        v = max(float(U.max()) - self.umax, self.umin - float(U.min()))
        if self.slew is not None:
            dU = np.diff(np.concatenate([[u_prev], U]))
            v = max(v, float(np.abs(dU).max()) - self.slew * self.Ts)
        return v

    def rounding_tolerance(self, x0, s: float, u_prev: float) -> float:
        """Bound on the rounding difference of two evaluations of the unconstrained u_0, V.

        Two implementations of the same linear map differ by about cond(Ht) * eps times the sum of
        the magnitudes of the terms; a factor 100 covers the different summation orders.
        """
        mag = float(self.Kx_abs[0] @ np.abs(x0) + self.Ks_abs[0] * abs(s) + self.Kp_abs[0] * abs(u_prev))
        return 1e-12 + 100.0 * min(self.cond, 1e12) * 2.2e-16 * max(mag, 1.0)

    # --- QPs
    def _build_cvx(self):
        import cvxpy as cp
        N = self.N
        g = cp.Parameter(N)
        up = cp.Parameter()
        U = cp.Variable(N)
        Lh = np.linalg.cholesky(self.Ht)
        cons = [U >= self.umin, U <= self.umax]
        if self.slew is not None:
            ds = self.slew * self.Ts
            cons += [U[0] - up <= ds, up - U[0] <= ds, U[1:] - U[:-1] <= ds, U[:-1] - U[1:] <= ds]
        prob = cp.Problem(cp.Minimize(cp.sum_squares(Lh.T @ U) + 2 * g @ U), cons)
        self._cvx = (prob, g, up, U)

    def qp_clarabel(self, x0, s: float, u_prev: float) -> np.ndarray:
        """Solve the QP with cvxpy and ``solver=cp.CLARABEL`` (tight tolerances), V."""
        import cvxpy as cp
        if self._cvx is None:
            self._build_cvx()
        prob, g, up, U = self._cvx
        g.value = self.gradient_term(x0, s, u_prev)
        up.value = float(u_prev)
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12, tol_ktratio=1e-10,
                   max_iter=400)
        if prob.status not in ("optimal", "optimal_inaccurate") or U.value is None:
            raise RuntimeError(f"CLARABEL status {prob.status}")
        return np.asarray(U.value, float)

    def qp_active_set(self, x0, s: float, u_prev: float, guess=None, max_iter: int = 60):
        """Exact box-constrained QP by an active-set iteration, accepted only if KKT holds, V.

        Returns None (caller falls back to CLARABEL) with slew limits, or when no KKT point was
        found.  A point satisfying the KKT conditions of this strictly convex QP is its unique
        minimiser, whatever route found it.
        """
        if self.slew is not None:
            return None
        N = self.N
        g = self.gradient_term(x0, s, u_prev)
        H = self.Ht
        state = np.zeros(N, int)   # -1 at u_min, +1 at u_max, 0 free
        if guess is not None:
            state[np.asarray(guess) <= self.umin + 1e-12] = -1
            state[np.asarray(guess) >= self.umax - 1e-12] = 1
        scale = max(1.0, float(np.max(np.abs(g))))
        for _ in range(max_iter):
            U = np.where(state < 0, self.umin, np.where(state > 0, self.umax, 0.0))
            F = state == 0
            if F.any():
                rhs = -(g[F] + H[np.ix_(F, ~F)] @ U[~F])
                U[F] = np.linalg.solve(H[np.ix_(F, F)], rhs)
            grad = H @ U + g
            lo_v = F & (U < self.umin - 1e-13)
            hi_v = F & (U > self.umax + 1e-13)
            if lo_v.any() or hi_v.any():
                viol = np.where(lo_v, self.umin - U, 0.0) + np.where(hi_v, U - self.umax, 0.0)
                i = int(np.argmax(viol))
                state[i] = -1 if lo_v[i] else 1
                continue
            # multipliers: at u_min grad >= 0, at u_max grad <= 0
            bad = ((state < 0) & (grad < -1e-12 * scale)) | ((state > 0) & (grad > 1e-12 * scale))
            if bad.any():
                i = int(np.argmax(np.abs(np.where(bad, grad, 0.0))))
                state[i] = 0
                continue
            if F.any() and np.max(np.abs(grad[F])) > 1e-9 * scale:
                return None
            return U
        return None

    def optimality_gap(self, U: np.ndarray, x0, s: float, u_prev: float) -> tuple:
        """Frank-Wolfe gap of a point of the box QP: ``J(U) - J* <= gap`` for U in the box (a proof).

        J is convex, so ``J* >= J(U) + min_{V in box} grad J(U)'(V - U)``; the minimum over the box is
        exact componentwise (V_i at u_min where grad_i > 0, at u_max where grad_i < 0).  Returns
        (gap, rounding bound of its evaluation: 4 N eps sum_i (|P||U| + |q|)_i |U_i - V_i|).
        Slew limits (not a box): (inf, 0).
        """
        if self.slew is not None:
            return math.inf, 0.0
        U = np.asarray(U, float)
        q = 2.0 * self.gradient_term(x0, s, u_prev)
        grad = self.Hj @ U + q
        V = np.where(grad > 0, self.umin, self.umax)
        w = np.abs(U - V)
        gap = float(np.sum(grad * (U - V)))
        rnd = 4 * self.N * 2.220446049250313e-16 * float(np.sum((np.abs(self.Hj) @ np.abs(U) + np.abs(q)) * w))
        return gap, rnd

    def distance_bound(self, Ua: np.ndarray, Uc: np.ndarray, x0, s: float, u_prev: float) -> float:
        """Proven bound on |Ua_0 - Uc_0| (V) from the objective values alone, for the box QP.

        For U in the box, ``J(U) - J* = grad J(U*)'(U - U*) + (U - U*)' Ht (U - U*) >= d' Ht d``
        (first-order optimality of U*), and ``d_0^2 <= (Ht^-1)_00 d' Ht d`` (Cauchy-Schwarz in the
        Ht norm).  With ``J* >= J(Ua) - gap(Ua)`` (:meth:`optimality_gap`) and the clipped ``Uc'`` of
        ``Uc``: ``|Uc'_0 - U*_0| <= sqrt((Ht^-1)_00 (J(Uc') - J(Ua) + gap))``, ``|Ua_0 - U*_0| <=
        sqrt((Ht^-1)_00 gap)``; ``J(Uc') - J(Ua) = (Uc' - Ua)'(Ht (Uc' + Ua) + 2 g)`` evaluated as a
        difference, its rounding bounded by 4 N eps sum |Uc' - Ua| (|Ht| (|Uc'| + |Ua|) + 2 |g|).  No
        solver tolerance is trusted: it holds for any two points, and it is small only when Uc is
        nearly optimal.  Infinite with slew limits.
        """
        if self.slew is not None:
            return math.inf
        if not hasattr(self, "_h00"):
            self._h00 = float(np.linalg.solve(self.Ht, np.eye(self.N)[0])[0])
        Ua = np.asarray(Ua, float)
        Uc = np.asarray(Uc, float)
        Ucl = np.clip(Uc, self.umin, self.umax)
        g = self.gradient_term(x0, s, u_prev)
        gap, rgap = self.optimality_gap(Ua, x0, s, u_prev)
        gap = max(gap, 0.0) + rgap
        d = Ucl - Ua
        dJ = float(d @ (self.Ht @ (Ucl + Ua) + 2.0 * g))
        rdJ = 4 * self.N * 2.220446049250313e-16 * float(np.abs(d) @ (np.abs(self.Ht) @ (np.abs(Ucl) + np.abs(Ua))
                                                                       + 2.0 * np.abs(g)))
        ec = math.sqrt(self._h00 * max(dJ + rdJ + gap, 0.0))
        ea = math.sqrt(self._h00 * gap)
        return abs(float(Uc[0] - Ucl[0])) + ec + ea

    def osqp_tolerance(self, U: np.ndarray, x0, s: float, u_prev: float, settings: dict) -> float:
        """Bound on |u_0(OSQP) - u_0(exact)| from the OSQP termination tolerances, V.

        OSQP (min 1/2 U'P U + q'U s.t. l <= A U <= u; here P = Hessian of J = 2 Ht, q = 2 g, A = I for
        the box) stops when ``||A x - z||_inf <= eps_p = eps_abs + eps_rel max(||A x||, ||z||)`` and
        ``||P x + q + A'y||_inf <= eps_d = eps_abs + eps_rel max(||P x||, ||A'y||, ||q||)``, with
        z in the box and y in its normal cone at z (true by construction of ADMM's z/y updates).
        Then z solves exactly the QP with q' = q - r_dual + P r_prim.  With the active set of the
        exact solution unchanged by that perturbation, the free components move by
        ``-P_FF^-1 dq_F``, so |z_0 - U*_0| <= ||row_0(P_FF^-1)||_1 (eps_d + ||P_F:||_inf eps_p) if u_0 is
        free, and |x_0 - z_0| <= eps_p; synth applies clip(x_0), and clip is 1-Lipschitz.  A factor
        of 2 covers the unscaled-vs-scaled residual checks of OSQP.  Assumes OSQP minimises J itself
        (objective scaling 1): a solver fed c*J would have residuals c times larger, tolerance c
        times smaller.
        """
        eps_abs = float(settings.get("eps_abs", 1e-3))
        eps_rel = float(settings.get("eps_rel", 1e-3))
        if "rho" in settings:
            # the certified ADMM step: the bound holds for every rho > 0 (y = rho (v - Pi v) is in the normal
            # cone at z = Pi v), and for no other
            rho = settings["rho"]
            if not (isinstance(rho, (int, float)) and not isinstance(rho, bool) and math.isfinite(rho) and rho > 0):
                return math.inf
        P = self.Hj
        q = 2.0 * self.gradient_term(x0, s, u_prev)
        y = -(P @ U + q)
        eps_p = eps_abs + eps_rel * max(float(np.max(np.abs(U))), 1e-300)
        eps_d = eps_abs + eps_rel * max(float(np.max(np.abs(P @ U))), float(np.max(np.abs(y))),
                                        float(np.max(np.abs(q))))
        F = (U > self.umin + 1e-9) & (U < self.umax - 1e-9)
        tol = eps_p
        if F[0]:
            PFF = P[np.ix_(F, F)]
            row = np.linalg.solve(PFF, np.eye(int(F.sum()))[0])
            tol += float(np.sum(np.abs(row))) * (eps_d + float(np.max(np.sum(np.abs(P[F]), axis=1))) * eps_p)
        return 2.0 * tol

    def linear_equivalent(self) -> tuple:
        """The unconstrained law as a two-input LTI controller; states [xa (n+1); u_prev].

        Returns
        -------
        A, Br, By, C, Dr, Dy : ndarray / float
            ``xi' = A xi + Br r + By y``, ``u = C xi + Dr r + Dy y``.
        """
        n, Kx, Ks, Kp = self.n, self.Kx[0], self.Ks[0], self.Kp[0]
        # xf = (I - M Ca) xa + M y;  u = Kx xf[:n] + Ks (r - xf[n]) + Kp up
        E = np.eye(n + 1) - np.outer(self.M, self.Ca)
        kf = np.concatenate([Kx, [-Ks]])                 # u from xf
        C = np.concatenate([kf @ E, [Kp]])
        Dr, Dy = float(Ks), float(kf @ self.M)
        m = n + 2
        A = np.zeros((m, m))
        A[:n + 1, :n + 1] = self.Aa @ E + np.outer(self.Ba, C[:n + 1])
        A[:n + 1, n + 1] = self.Ba * C[n + 1]
        A[n + 1] = C
        Br = np.concatenate([self.Ba * Dr, [Dr]])
        By = np.concatenate([self.Aa @ self.M + self.Ba * Dy, [Dy]])
        return A, Br, By, C, Dr, Dy


# ----------------------------------------------------------------------------------------------
# trajectories written by synth (for MPC replay)
# ----------------------------------------------------------------------------------------------
_CSV_CACHE: dict = {}  # the last CSVs read, by their bytes' digest: each MPC scenario's CSV is read twice in a row


def read_csv(path) -> dict:
    """Read a synth trajectory CSV.

    Parameters
    ----------
    path : str or Path
        ``t,r,y,u[,u_cmd]`` per sample (t in s, r and y in the output unit, u in V).

    Returns
    -------
    dict
        Column name -> list of float, and ``digits``: the most significant digits any y or u value
        carries, i.e. the precision of the format synth wrote (``%.10g`` -> 10, ``%.17g`` -> 17,
        which round-trips doubles). The caller must not change the lists (a re-read of an unchanged
        file returns the same ones).
    """
    data = Path(path).read_bytes()
    key = hashlib.sha256(data).hexdigest()
    if key in _CSV_CACHE:
        return _CSV_CACHE[key]
    rd = csv.reader(io.StringIO(data.decode("utf-8"), newline=""))
    head = next(rd)
    rows = list(rd)
    cols: dict = {h: [float(r[i]) for r in rows if i < len(r)] for i, h in enumerate(head)}

    def sig(v: str) -> int:  # significant digits of one printed number (at most its length)
        return len(v.lstrip("+-").lower().split("e")[0].replace(".", "").lstrip("0").rstrip("0"))
    # the most digits: the strings longest first, until none left can carry more than found
    texts = sorted((r[i] for i, h in enumerate(head) if h in ("y", "u") for r in rows if i < len(r)), key=len,
                   reverse=True)
    digits = 1
    for v in texts:
        if len(v) <= digits:
            break
        digits = max(digits, sig(v))
    cols["digits"] = digits
    if len(_CSV_CACHE) >= 4:
        _CSV_CACHE.pop(next(iter(_CSV_CACHE)))
    _CSV_CACHE[key] = cols
    return cols


def mpc_trajectories(spec_rel: str, out_dir: Path, root: Path = ROOT, timeout: float = 900.0,
                     controllers=None) -> Path:
    """Have synth write its per-scenario CSVs for a spec; returns ``out_dir/<stem>``.

    Uses ``synth verify SPEC [--controllers DIR] --out DIR`` when ``synth verify --help`` lists
    ``--out``: synth re-simulates the certificate ``<controllers>/<stem>.json`` (default: its
    ``controllers/``) without re-solving and writes ``t,r,y,u,u_cmd`` with 17 significant digits.
    Else (older synth) ``synth compile SPEC --out DIR --no-lock --no-report --no-physical-limit``.

    Parameters
    ----------
    spec_rel : str
        Spec path, relative to ``root`` or absolute.
    out_dir : Path
        Directory to write into.
    root : Path
        Repository root (working directory of the subprocess).
    timeout : float
        s.
    controllers : Path, optional
        Directory holding the certificate to re-simulate as ``<spec stem>.json``.

    Returns
    -------
    Path
    """
    exe = Path(sys.executable).parent / "synth"
    cmd0 = [str(exe)] if exe.exists() else [sys.executable, "-m", "synth.cli"]
    stem = Path(spec_rel).stem
    target = Path(out_dir) / stem
    if target.is_dir() and any(target.glob("*.csv")):
        return target
    try:
        hlp = subprocess.run(cmd0 + ["verify", "--help"], cwd=root, capture_output=True, text=True, timeout=120,
                             check=False)
        has_out = "--out" in hlp.stdout
    except (OSError, subprocess.TimeoutExpired):
        has_out = False
    if has_out:
        cmd = cmd0 + ["verify", str(spec_rel), "--out", str(out_dir)]
        if controllers is not None:
            cmd += ["--controllers", str(controllers)]
    else:
        cmd = cmd0 + ["compile", str(spec_rel), "--out", str(out_dir), "--no-lock", "--no-report",
                      "--no-physical-limit"]
    env = dict(os.environ)
    env.pop("SYNTH_PLANTS", None)
    p = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=timeout, env=env, check=False)
    if not target.is_dir() or not any(target.glob("*.csv")):
        raise RuntimeError(f"{' '.join(cmd)} wrote no CSV (exit {p.returncode}): {p.stderr[-2000:]}{p.stdout[-1000:]}")
    return target


# ----------------------------------------------------------------------------------------------
# the checker
# ----------------------------------------------------------------------------------------------
@dataclass
class CheckReport:
    """Result of checking one certificate."""

    cert: str
    failures: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    stats: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.failures


def certificate_files(root: Path = ROOT) -> list:
    """The committed certificates.

    Parameters
    ----------
    root : Path
        Repository root.

    Returns
    -------
    list of Path
        ``root/controllers/*.json``, sorted.
    """
    return sorted(Path(root, "controllers").glob("*.json"))


def _fmt(x) -> str:
    return repr(float(x)) if isinstance(x, (float, np.floating)) else repr(x)


class _Ctx:
    def __init__(self, cert_path: Path, cert: dict, report: CheckReport):
        self.name = Path(cert_path).name
        self.cert = cert
        self.report = report

    def fail(self, where: str, what: str, mine, theirs, note: str = "", label: str = "certificate") -> None:
        msg = f"{self.name}: [{where}] {what}: checker {_fmt(mine)} vs {label} {_fmt(theirs)}"
        if note:
            msg += f" ({note})"
        self.report.failures.append(msg)

    def problem(self, where: str, text: str) -> None:
        self.report.failures.append(f"{self.name}: [{where}] {text}")

    def close(self, where: str, what: str, mine, theirs, rtol: float = RTOL, atol: float = ATOL,
              stat: str | None = None, note: str = "") -> bool:
        try:
            a = float(mine)
        except (TypeError, ValueError):
            a = mine
        try:
            b = number(theirs)
        except (TypeError, ValueError):
            self.fail(where, what, mine, theirs, "certificate value is not a number")
            return False
        if isinstance(a, float) and (math.isnan(a) and math.isnan(b)):
            return True
        if isinstance(a, float) and (math.isinf(a) or math.isinf(b)):
            if a == b:
                return True
            self.fail(where, what, mine, theirs, note)
            return False
        _record(stat or what.split("[")[0], a, b, self.name, where)
        if not math.isclose(a, b, rel_tol=rtol, abs_tol=atol):
            self.fail(where, what, a, b, note or f"tol rel {rtol:g} abs {atol:g}")
            return False
        return True

    def equal(self, where: str, what: str, mine, theirs, note: str = "") -> bool:
        if mine != theirs:
            self.fail(where, what, mine, theirs, note)
            return False
        return True


def check_certificate(cert_path, root=None, plant_dir=None, spec_path=None, trajectory_dir=None,
                      synth_out_dir=None, mpc_qp_budget: int = 1200) -> CheckReport:
    """Check one certificate against its spec and plant files by independent re-computation.

    Parameters
    ----------
    cert_path : str or Path
        Certificate JSON file.
    root : Path, optional
        Repository root the certificate's relative paths (``spec``, plant ``file``) refer to
        (default: this repository).
    plant_dir : Path, optional
        Directory of the plant library (default ``root/plants``); plant files are looked up there by
        file name, so a test can point the checker at modified copies.
    spec_path : Path, optional
        Use this spec file instead of ``root/cert["spec"]``.
    trajectory_dir : Path, optional
        Directory with synth's per-scenario CSVs of this spec (MPC replay); default: produced by
        running synth in a subprocess into ``synth_out_dir``.
    synth_out_dir : Path, optional
        Where synth may write its CSVs (default: a directory under the system temp dir).
    mpc_qp_budget : int
        Largest number of CLARABEL solves per MPC certificate in the replay; further QP samples are
        checked against the KKT-certified active-set solution (each still compared with synth).

    Returns
    -------
    CheckReport

    Raises
    ------
    CertificateMismatch
        If anything disagrees; the message lists every disagreement.
    """
    report = _run(Path(cert_path), Path(root) if root else ROOT, plant_dir, spec_path, trajectory_dir, synth_out_dir,
                  mpc_qp_budget)
    if report.failures:
        raise CertificateMismatch(f"{len(report.failures)} disagreement(s) in {Path(cert_path).name}:\n  "
                                  + "\n  ".join(report.failures))
    return report


def _strict_json(cx: _Ctx, cert_path: Path) -> None:
    """Non-finite numbers must be the strings "inf", "-inf", "nan": no NaN/Infinity tokens, no other spelling."""
    bad = []

    def const(tok):
        bad.append(tok)
        return math.nan
    with open(cert_path, encoding="utf-8") as fh:
        doc = json.load(fh, parse_constant=const)
    if bad:
        cx.problem("certificate", f"not strict JSON: bare {sorted(set(bad))} (non-finite numbers are written as the "
                                  "strings \"inf\", \"-inf\", \"nan\")")
    odd = set()

    def walk(x):
        if isinstance(x, dict):
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)
        elif isinstance(x, str) and x.strip().lower() in ("+inf", "infinity", "-infinity", "+infinity"):
            odd.add(x)
    walk(doc)
    if odd:
        cx.problem("certificate", f"non-finite numbers spelled {sorted(odd)} (the strings are \"inf\", \"-inf\", "
                                  "\"nan\")")


def _run(cert_path: Path, root: Path, plant_dir, spec_path, trajectory_dir, synth_out_dir, qp_budget) -> CheckReport:
    cert = load_json(cert_path)
    report = CheckReport(cert_path.name)
    cx = _Ctx(cert_path, cert, report)
    _strict_json(cx, cert_path)
    plant_dir = Path(plant_dir) if plant_dir else root / "plants"
    # ---- 1. files and hashes
    spec_file = Path(spec_path) if spec_path else root / cert["spec"]
    if not spec_file.is_file():
        cx.problem("files", f"spec file {spec_file} does not exist")
        return report
    cx.equal("files", f"spec sha256 of {cert['spec']}", sha256_file(spec_file), cert.get("spec_sha256"))
    rows = cert.get("plants")
    if not rows:
        rows = [{"name": cert.get("plant"), "role": "nominal", "file": cert.get("plant_file"),
                 "sha256": cert.get("plant_sha256"), "form_used": cert.get("plant_form_used")}]
        report.notes.append("certificate has no plants table: fell back to plant/plant_file/plant_sha256")
    else:
        # the top-level nominal fields must agree with the table's nominal row
        nom = rows[0]
        for k_top, k_row in (("plant", "name"), ("plant_file", "file"), ("plant_sha256", "sha256")):
            if k_top in cert and cert[k_top] != nom.get(k_row):
                cx.fail("files", f"{k_top} vs plants[0].{k_row}", nom.get(k_row), cert[k_top])

    def plant_path(name_or_file: str) -> Path:
        return plant_dir / Path(name_or_file).name

    # ---- 2. plants from their files
    models = []          # PlantModel per member, in certificate order
    for row in rows:
        nm = row.get("name")
        if row.get("role") == "design_sample" or not row.get("file"):
            if row.get("role") != "design_sample":
                cx.problem(f"plant {nm}", "plant row has no file and is not a design sample")
            if "num" not in row or "den" not in row:
                cx.problem(f"plant {nm}", "design sample has no recorded num/den")
                continue
            num, den = normalise_tf(row["num"], row["den"])
            base = models[0] if models else None
            models.append(PlantModel(nm, tuple(num.tolist()), tuple(den.tolist()), base.Ts if base else 0.0,
                                     base.output_unit if base else "", base.band_hz if base else (0, math.inf),
                                     "recorded"))
            continue
        pf = plant_path(row["file"])
        if not pf.is_file():
            cx.problem(f"plant {nm}", f"plant file {pf} does not exist")
            return report
        digest = sha256_file(pf)
        cx.equal(f"plant {nm}", f"plant file sha256 of {row['file']}", digest, row.get("sha256"))
        try:
            pm = rig.with_computation_delay(build_plant(pf), spec_file)
        except (ValueError, KeyError, TypeError) as exc:
            cx.problem(f"plant {nm}", f"cannot build plant: {exc}")
            return report
        if pm.name != nm:
            cx.fail(f"plant {nm}", "plant name in file", pm.name, nm)
        if row.get("form_used") is not None:
            cx.equal(f"plant {nm}", "form_used", pm.form, row.get("form_used"))
        if "num" in row and "den" in row:
            _compare_coeffs(cx, f"plant {nm}", "plant num", pm.num, row["num"], den=False)
            _compare_coeffs(cx, f"plant {nm}", "plant den", pm.den, row["den"], den=True)
        models.append(pm)
    if not models:
        return report
    nominal = models[0]
    Ts = nominal.Ts
    if "Ts" in cert.get("controller", {}):
        cx.close("controller", "Ts", Ts, cert["controller"]["Ts"], rtol=1e-12, atol=0.0)
    spec = read_spec(spec_file, nominal.output_unit, Ts)
    rig.augment(cx, spec, spec_file, cert, Ts, nominal.output_unit)
    amplitude.read(cx, spec, spec_file)  # spec.amplitude: the source scenario and multiples, or None
    for k in spec.unknown:
        cx.problem("spec", f"requirement key {k} is unknown to the checker (cannot verify it)")
    # the spec's plants must be the certificate's named plants, in order
    named = [m for m, r in zip(models, rows) if r.get("role") != "design_sample"]
    spec_names = [Path(p).stem for p in spec.plants]
    cx.equal("plants", "named plants (spec vs certificate)", spec_names, [m.name for m in named])
    if cert.get("plant") is not None:
        cx.equal("plants", "nominal plant (spec plant: vs certificate plant)", spec_names[0], cert.get("plant"))
    for m in models[1:]:
        if not math.isclose(m.Ts, Ts) or m.output_unit != nominal.output_unit:
            cx.problem(f"plant {m.name}", f"sample time/unit {m.Ts}/{m.output_unit} differ from the nominal's")
    act = cert.get("actuator", {})
    cx.close("actuator", "min_V", spec.u_min, act.get("min_V"), rtol=0, atol=0)
    cx.close("actuator", "max_V", spec.u_max, act.get("max_V"), rtol=0, atol=0)

    # ---- 3. controller consistency
    c = cert["controller"]
    try:
        ctrl = controller_from_cert(c["state_space"])
    except (KeyError, ValueError, TypeError) as exc:
        cx.problem("controller", f"cannot read state_space: {exc}")
        return report
    _check_consistency(cx, ctrl, c["num"], c["den"], Ts, "state_space")
    if c.get("type") == "pid":
        _check_pid(cx, c, ctrl, Ts, spec)
    if c.get("type") in ("lqr", "mpc") or "saturated_mode_eigenvalues" in c:
        _check_saturated_mode(cx, c, ctrl, Ts)

    # ---- uncertainty design samples must be the sets' first members
    unc = (cert.get("verification") or {}).get("uncertainty") or []
    _check_design_samples(cx, rows, unc, spec, models)
    design_names = {r.get("name") for r in rows if r.get("role") == "design_sample"}

    # ---- 4./5. per member: scenarios and loop
    ver = cert.get("verification") or {}
    cert_scen = {s["name"]: s for s in ver.get("scenarios", [])}
    multi = len(models) > 1
    expected_names = []
    freq = ver.get("frequency") or {}
    freq_reqs = list(freq.get("requirements") or [])
    member_freq = {p.get("plant"): p for p in (freq.get("plants") or [])}
    is_mpc = c.get("type") == "mpc"
    law = None
    if is_mpc:
        # the rho record is of the spec's scenarios (the design's runs), not of its amplitude checks
        law = _mpc_setup(cx, c, spec, nominal, ctrl, Ts, amplitude.spec_entries(ver.get("scenarios") or []))
    if c.get("type") in ("lqr", "mpc"):
        _check_observer_noise(cx, c, ctrl, nominal, Ts, law)
    traj = None
    member_pass = {}
    all_ok = True
    entailed = _reachability(cx, cert, spec, named)
    _settling_proofs(cx, cert, spec, named, entailed)
    unexcused: list = []
    for mi, pm in enumerate(models):
        sc_pass = True
        # the spec's scenarios, then this member's amplitude checks (amplitude.py), judged the same way
        for sc in spec.scenarios + amplitude.rungs(spec, pm, ctrl, law, cert_scen, multi):
            nm = f"{sc.name}@{pm.name}" if multi else sc.name
            expected_names.append(nm)
            cs = cert_scen.get(nm)
            if cs is None:
                cx.problem(nm, "scenario missing from the certificate" + amplitude.what(sc))
                all_ok = False
                continue
            if cs.get("plant") is not None and cs.get("plant") != pm.name:
                cx.fail(nm, "scenario plant", pm.name, cs.get("plant"))
            amplitude.check_meta(cx, nm, sc, cs)
            sc = rig.loaded(sc, pm)  # a load at the plant's input: G0 l added to the output disturbance
            if is_mpc:
                if law is None:
                    ok_s = _check_mpc_scenario_without_law(cx, nm, sc, spec, pm, ctrl, cs)
                else:
                    if traj is None:
                        traj = _get_trajectories(cx, cert, root, trajectory_dir, synth_out_dir, cert_path,
                                                 spec_file)
                    ok_s = _check_mpc_scenario(cx, nm, sc, spec, pm, law, rig.strip(sc, cs), traj, qp_budget, c,
                                               entailed, unexcused)
                ok_s = rig.check(cx, nm, sc, pm, ctrl, rig.csv_output(traj, nm, cs), cs, ok_s, unexcused)
            else:
                y, u, uc = simulate_loop(pm, ctrl, sc.r, sc.d, sc.noise, spec.u_min, spec.u_max)
                _sensitivity(cx, nm, pm, ctrl, sc, spec, y, u)
                ok_s = _compare_scenario(cx, nm, sc, spec, pm, y, u, uc, rig.strip(sc, cs), entailed,
                                         unexcused=unexcused)
                ok_s = rig.check(cx, nm, sc, pm, ctrl, y, cs, ok_s, unexcused)
                if pm.name not in design_names:  # a cross-check of our definitions: the named plants suffice
                    _stepinfo_cross_check(cx, nm, sc, spec, pm, ctrl, y, u)
            sc_pass = sc_pass and ok_s
        fr_ok = _check_loop(cx, pm, ctrl, c, spec, freq, freq_reqs, multi, mi == 0, member_freq.get(pm.name),
                            unexcused)
        member_pass[pm.name] = sc_pass and fr_ok
        all_ok = all_ok and sc_pass and fr_ok
    extra = amplitude.unexpected(cx, sorted(set(cert_scen) - set(expected_names)), spec, cert_scen)
    if extra:
        cx.problem("scenarios", f"certificate has scenarios the spec does not define: {extra}")
    if multi and member_freq:
        for pm in models:
            mf = member_freq.get(pm.name)
            if mf is None:
                cx.problem(f"loop@{pm.name}", "member missing from frequency.plants")
            elif "passed" in mf:
                cx.equal(f"loop@{pm.name}", "member passed", member_pass[pm.name], mf["passed"])
        extra_m = sorted(set(member_freq) - {m.name for m in models})
        if extra_m:
            cx.problem("loop", f"frequency.plants lists unknown members {extra_m}")
    # ---- 8. uncertainty sets
    unc_ok = _check_uncertainty(cx, unc, spec, nominal, ctrl, c, models)
    # ---- overall verdict
    _check_verdict(cx, cert, spec, entailed, unexcused, unc_ok, all_ok, known=not (law is None and is_mpc))
    return report


VERDICTS = ("pass", "infeasible_as_expected", "fail")


def _check_verdict(cx: _Ctx, cert: dict, spec: SpecData, exc: _Excuses, unexcused: list, unc_ok: bool,
                   all_ok: bool, known: bool = True) -> str | None:
    """Re-derive the certificate's verdict and its ``passed`` / ``expected_infeasible_ok`` fields.

    * ``infeasible_as_expected``: the spec declares ``expect_infeasible``, every declared proof kind
      is in the diagnosis and verified by the checker, every failed requirement is excused by a
      verified proof (:class:`_Excuses`), and every uncertainty set's pass-fraction requirement holds;
    * ``pass``: nothing declared, no proof in the diagnosis, every requirement met;
    * ``fail``: anything else (a proof the spec does not declare included).

    ``passed`` is verdict == "pass" and ``expected_infeasible_ok`` verdict == "infeasible_as_expected".
    ``verification.proofs`` must list the diagnosis' proof kinds.  ``known`` False (an MPC certificate
    without its law): the verdict cannot be re-derived; only the fields' consistency is checked.
    """
    exp = set(spec.expect_infeasible)
    cx.equal("certificate", "expect_infeasible", sorted(exp), sorted(cert.get("expect_infeasible") or []))
    diag_kinds = {d.get("requirement") for d in cert.get("diagnosis") or []}
    for k in sorted(str(k) for k in diag_kinds - set(_Excuses.KINDS)):
        cx.problem("certificate", f"diagnosis entry of kind {k!r} is no proof the checker knows")
    for k in sorted(diag_kinds & set(_Excuses.KINDS) - exc.verified):
        cx.problem("certificate", f"the diagnosis claims a {k} proof the checker does not confirm")
    proofs = (cert.get("verification") or {}).get("proofs")
    if proofs is not None:
        cx.equal("certificate", "verification.proofs (the diagnosis' proof kinds)", sorted(str(k) for k in diag_kinds),
                 sorted(proofs))
    v_cert = cert.get("verdict")
    if v_cert is not None:
        if v_cert not in VERDICTS:
            cx.problem("certificate", f"verdict {v_cert!r} is not one of {VERDICTS}")
        cx.equal("certificate", "passed (= verdict == 'pass')", v_cert == "pass", cert.get("passed"))
        cx.equal("certificate", "expected_infeasible_ok (= verdict == 'infeasible_as_expected')",
                 v_cert == "infeasible_as_expected", cert.get("expected_infeasible_ok"))
    if not known:
        return None
    found = exc.verified & diag_kinds
    if exp:
        ok = exp <= found and not unexcused and unc_ok
        mine = "infeasible_as_expected" if ok else "fail"
    else:
        mine = "pass" if (all_ok and unc_ok and not unexcused and not diag_kinds) else "fail"
    why = []
    if exp - found:
        why.append(f"declared proofs not confirmed: {sorted(exp - found)}")
    if not exp and diag_kinds:
        why.append(f"proofs the spec does not declare: {sorted(str(k) for k in diag_kinds)}")
    if unexcused:
        why.append(f"{len(unexcused)} failed requirement(s) without a valid excuse, e.g. {unexcused[:3]}")
    if not unc_ok:
        why.append("an uncertainty set's requirement is not met")
    if v_cert is not None:
        cx.equal("certificate", "verdict", mine, v_cert, "; ".join(why))
    else:
        cx.equal("certificate", "passed", mine == "pass", cert.get("passed"), "; ".join(why))
        cx.equal("certificate", "expected_infeasible_ok", mine == "infeasible_as_expected",
                 cert.get("expected_infeasible_ok"))
    return mine


def _compare_coeffs(cx: _Ctx, where: str, what: str, mine, theirs, den: bool) -> None:
    a = np.asarray(mine, float)
    b = np.asarray(theirs, float)
    if den:
        b = _trim(b)
        b = b / b[0]
    else:
        b = _trim(b)
    L = max(len(a), len(b))
    a = np.concatenate([np.zeros(L - len(a)), a])
    b = np.concatenate([np.zeros(L - len(b)), b])
    scale = max(float(np.max(np.abs(a))), float(np.max(np.abs(b))), 1e-300)
    d = float(np.max(np.abs(a - b))) / scale
    _record(what, 0.0, d, cx.name, where)
    if d > PLANT_RTOL:
        cx.fail(where, what, a.tolist(), b.tolist(), f"max |diff|/max|coef| = {d:.3g} > {PLANT_RTOL:g}")


def _ld_ss_response(A, B, C, D, z) -> np.ndarray:
    """C (zI - A)^-1 B + D in extended precision (numpy clongdouble), batched over z."""
    CLD = np.clongdouble
    A = np.asarray(A, float)
    m = A.shape[0]
    z = np.asarray(z).astype(CLD)
    if m == 0:
        return np.full(z.shape, CLD(D))
    M = z[:, None, None] * np.eye(m, dtype=CLD)[None] - A.astype(CLD)[None]
    b = np.broadcast_to(np.asarray(B, float).astype(CLD), (z.size, m)).copy()
    K = np.arange(z.size)
    for i in range(m):
        p = i + np.argmax(np.abs(M[:, i:, i]), axis=1)
        Mi, Mp = M[K, i].copy(), M[K, p].copy()
        M[K, i], M[K, p] = Mp, Mi
        bi, bp = b[K, i].copy(), b[K, p].copy()
        b[K, i], b[K, p] = bp, bi
        for j in range(i + 1, m):
            fct = M[:, j, i] / M[:, i, i]
            M[:, j, i:] -= fct[:, None] * M[:, i, i:]
            b[:, j] -= fct * b[:, i]
    x = np.zeros((z.size, m), dtype=CLD)
    for i in range(m - 1, -1, -1):
        x[:, i] = (b[:, i] - np.sum(M[:, i, i + 1:] * x[:, i + 1:], axis=1)) / M[:, i, i]
    return x @ np.asarray(C, float).astype(CLD) + CLD(D)


def _ld_polyresp(num, den, z) -> np.ndarray:
    CLD = np.clongdouble
    z = np.asarray(z).astype(CLD)
    return np.polyval(np.asarray(num, float).astype(CLD), z) / np.polyval(np.asarray(den, float).astype(CLD), z)


def _near_one(values) -> complex | None:
    v = np.asarray(values, complex)
    return complex(v[np.argmin(np.abs(v - 1))]) if v.size else None


def _check_consistency(cx: _Ctx, ctrl: Controller, num, den, Ts: float, what: str, other=None) -> None:
    """C(z) of the realisation (feedback path) vs num/den on 6000 frequencies from 1e-4 Hz to Nyquist.

    Criterion (brief): max |C_ss - C_numden| / max |C_numden| <= 1e-9.  Evaluated in extended
    precision (80-bit long double), so the measure is the difference of the rational functions the
    certificate's numbers define, not rounding of the evaluation (in double, polyval near a pole at
    z = 1 loses ~1e-11 relative by itself).  The grid starts at 1e-4 Hz, the lowest frequency the
    tool analyses.  Where the criterion fails, two explanations that are not disagreements are
    accepted (and reported in the notes):

    * representation: no num/den stored as doubles represents C(z) more accurately than
      eps kappa(z) |C(z)|, kappa(z) = sum|num_i|/|num(z)| + sum|den_i|/|den(z)| (|z| = 1); allowed
      1e-9 max|C| + 4 eps kappa(z) |C(z)| (a few coefficient ulps);
    * integrator rounding: the two descriptions put their pole nearest z = 1 at lambda_1, lambda_2
      within INTEGRATOR_POLE_TOL = 1e-12 of 1 (both exact integrators up to rounding of the matrix
      entries: the certificates' are within 2e-14), and with each one's own pole removed,
      (z - lambda_i) C_i(z), they agree to 1e-9 (max-normalised).  At 1e-4 Hz, |z - 1| = 2.5e-6, so a
      pole shift of 1e-14 alone is 4e-9 of C there; a shift of 1e-12 moves a 10^4-sample simulation
      by ~1e-8 relative at most.

    A changed gain (>= 1e-3 |C|) or swapped num/den fails both.

    ``other``: compare against this controller (state space) instead of num/den.
    """
    f = freq_grid(Ts)
    th = 2 * math.pi * f * Ts
    z = np.cos(th.astype(np.longdouble)) + 1j * np.sin(th.astype(np.longdouble))
    Css = -_ld_ss_response(ctrl.A, ctrl.By, ctrl.C, ctrl.Dy, z)
    if other is None:
        Cnd = _ld_polyresp(num, den, z)
        lam2 = _near_one(np.roots(np.asarray(den, float))) if len(den) > 1 else None
        against = "num/den"
    else:
        Cnd = -_ld_ss_response(other.A, other.By, other.C, other.Dy, z)
        lam2 = _near_one(np.linalg.eigvals(other.A)) if other.m else None
        against = "state_space"
    ok = np.isfinite(Cnd) & np.isfinite(Css)
    scale = np.max(np.abs(Cnd[ok])) if ok.any() else math.inf
    diff = np.abs(Css - Cnd)
    d = float(np.max(diff) / scale) if ok.all() else math.inf
    _record(f"controller C(z) consistency vs {against} (max|diff|/max|C|)", 0.0, d, cx.name, what)
    if d <= CONSISTENCY_RTOL:
        return
    conv = "-(y_m -> u)" if ctrl.two_input else "e -> u"
    lam1 = _near_one(np.linalg.eigvals(ctrl.A)) if ctrl.m else None
    fl = f[diff.astype(float) > CONSISTENCY_RTOL * float(scale)]
    band = f"{fl.min():.3g}-{fl.max():.3g} Hz" if fl.size else "-"
    if ok.all() and other is None:
        zz = np.exp(1j * th)
        kap = np.zeros(f.size)
        for p_ in (np.asarray(num, float), np.asarray(den, float)):
            with np.errstate(all="ignore"):
                kap += float(np.sum(np.abs(p_))) / np.abs(np.polyval(p_, zz))
        allow = CONSISTENCY_RTOL * float(scale) + 4 * 2.220446049250313e-16 * kap * np.abs(Cnd.astype(complex))
        if np.all(diff.astype(float) <= allow):
            cx.report.notes.append(f"C(z) of {what} vs {against}: max|diff|/max|C| = {d:.3g} > {CONSISTENCY_RTOL:g} "
                                   f"at {band}, within 4 coefficient ulps of the num/den representation there")
            return
    if ok.all() and lam1 is not None and lam2 is not None and abs(lam2 - lam1) <= INTEGRATOR_POLE_TOL and \
            abs(lam1 - 1) <= INTEGRATOR_POLE_TOL and abs(lam2 - 1) <= INTEGRATOR_POLE_TOL:
        # remove each description's own near-integrator: (z - lambda_i) C_i is well conditioned at z -> 1
        G1 = (z - np.clongdouble(lam1)) * Css
        G2 = (z - np.clongdouble(lam2)) * Cnd
        dg = float(np.max(np.abs(G1 - G2)) / np.max(np.abs(G2)))
        _record(f"controller (z - lambda) C(z) consistency vs {against}", 0.0, dg, cx.name, what)
        if dg <= CONSISTENCY_RTOL:
            cx.report.notes.append(f"C(z) of {what} vs {against}: max|diff|/max|C| = {d:.3g} > {CONSISTENCY_RTOL:g} "
                                   f"at {band}, explained by their poles nearest z = 1 (1 - {complex(1 - lam1):.3g} "
                                   f"vs 1 - {complex(1 - lam2):.3g}): integrator rounding")
            return
    k = int(np.argmax(np.where(ok, diff, np.inf)))
    extra = ""
    if lam1 is not None and lam2 is not None:
        extra = f"; poles nearest z = 1: 1 - {complex(1 - lam1):.3g} vs 1 - {complex(1 - lam2):.3g}"
    cx.fail("controller", f"C(z) of {what} ({conv}) vs {against}, max|diff|/max|C|", d, 0.0,
            f"must be <= {CONSISTENCY_RTOL:g} on {len(f)} frequencies in [1e-4 Hz, Nyquist]; exceeded at {band}, "
            f"largest at {f[k]:.4g} Hz{extra}")


# ---------------------------------------------------------------------------------- PID parameters, saturated mode
def _pid_parts(form: str, Ts: float, T: float, z):
    """I(z), D(z) and the derivative's feedthrough g of the PID forms (README / spec comments).

    zoh, eq. (6-1): I = Ts/(z-1), D = (z-1)/(T (z - a)), a = exp(-Ts/T), g = 1/T;
    tustin, eq. (5-1) as printed: I = Ts/(z-1), D = (2/Ts)(z-1)/(z+1), g = 2/Ts.
    """
    LD = np.longdouble
    I = LD(Ts) / (z - 1)
    if form == "tustin":
        D = (LD(2) / LD(Ts)) * (z - 1) / (z + 1)
        g = 2.0 / Ts
        pole = -1.0
    else:
        a = np.exp(-LD(Ts) / LD(T))
        D = (z - 1) / (LD(T) * (z - a))
        g = 1.0 / T
        pole = float(a)
    return I, D, g, pole


def _check_pid(cx: _Ctx, c: dict, ctrl: Controller, Ts: float, spec: SpecData) -> None:
    """PID certificate: parameters vs realisation (both paths), setpoint weights, saturated-mode factor.

    With u = Kc (Kp (b r - y) + Ki I(r - y) + Kd D(c r - y)) the feedback path is
    C = Kc (Kp + Ki I + Kd D) and the reference path Cr = Kc (Kp b + Ki I + Kd c D); both are compared
    with the realisation's ``-(y_m -> u)`` and ``r -> u`` on the consistency grid (1e-9 of max |C|,
    extended precision).  Explicitly, as the realisation shows them: ``Dr = Kc (Kp b + Kd g c)``,
    ``Dy = -Kc (Kp + Kd g)`` (g the derivative's feedthrough), and per mode of A (left eigenvector w):
    the filter mode takes the reference with weight c, ``w Br = -c w By`` (in the documented basis,
    B = [[Ts, -Ts], [c, -1]]: Br of the filter state = c), the integrator mode ``w Br = -w By`` (it
    integrates r - y).  Saturated mode (voltage clamped, so u - u_cmd cancels the controller's own
    output): xc' = (A - aw C) xc + ...; its eigenvalues must be ``1 - Ts Ka Kc Ki`` (the integrator,
    = ``saturated_mode_factor``, required in [0, 1)) and the derivative filter's pole.  A filtered PID
    (``T_f``): the feedback path is that times F(z), rebuilt and checked by :mod:`.pid_filter`.
    """
    where = "controller pid"
    try:
        Kc, Kp, Ki, Kd = (float(c.get("Kc", 1.0)), float(c["Kp"]), float(c["Ki"]), float(c.get("Kd", 0.0)))
        T = float(c.get("T") or 0.0)
        Ka = float(c.get("Ka") or 0.0)
    except (KeyError, TypeError, ValueError) as exc:
        cx.problem(where, f"cannot read the PID parameters: {exc}")
        return
    form = str(c.get("form") or "zoh")
    b = float(c.get("b", 1.0))
    cw = float(c.get("c", 1.0))
    # --- spec consistency
    sc_ = spec.controller
    cx.equal(where, "form (spec controller.form)", str(sc_.get("form") or "zoh"), form)
    sw = sc_.get("setpoint_weights") or {}
    for nm_, v in (("b", b), ("c", cw)):
        want = sw.get(nm_, 1.0)
        if isinstance(want, (list, tuple)):
            if not float(want[0]) - 1e-12 <= v <= float(want[1]) + 1e-12:
                cx.fail(where, f"setpoint weight {nm_} within the spec's range {list(want)}", v, v)
        else:
            cx.close(where, f"setpoint weight {nm_} (spec)", float(want), v, rtol=0, atol=0)
    if sc_.get("derivative") is False:
        cx.close(where, "Kd (spec derivative: false)", 0.0, Kd, rtol=0, atol=0)
    df = sc_.get("derivative_filter")
    if df is not None and not isinstance(df, dict) and form == "zoh" and Kd != 0.0:
        cx.close(where, "T (spec derivative_filter)", quantity(df, "s"), T, rtol=1e-12, atol=0)
    elif isinstance(df, dict) and form == "zoh" and Kd != 0.0:
        lo_, hi_ = quantity(df["min"], "s"), quantity(df["max"], "s")
        if not lo_ * (1 - 1e-12) <= T <= hi_ * (1 + 1e-12):
            cx.fail(where, f"T within the spec's derivative_filter [{lo_}, {hi_}] s", T, T)
    aw_spec = sc_.get("anti_windup")
    if isinstance(aw_spec, (int, float)) and not isinstance(aw_spec, bool):
        cx.close(where, "Ka (spec anti_windup)", float(aw_spec), Ka, rtol=1e-12, atol=0)
    # measurement filter y_f = F y_m (tests/independent/pid_filter.py): the feedback path is C F, the reference not
    from . import pid_filter as pf_
    Tf = c.get("T_f")
    pf_.check_filter_spec(cx, where, sc_.get("measurement_filter"), Tf, Ts, quantity)
    Tf = float(Tf) if isinstance(Tf, (int, float)) and Tf > 0 else None
    # --- transfer functions from the parameters vs the realisation
    f = freq_grid(Ts)
    th = 2 * math.pi * f * Ts
    z = np.cos(th.astype(np.longdouble)) + 1j * np.sin(th.astype(np.longdouble))
    I, D, g, pole = _pid_parts(form, Ts, T if T > 0 else 1.0, z)
    LD = np.longdouble
    Cfb = LD(Kc) * (LD(Kp) + LD(Ki) * I + LD(Kd) * D)
    if Tf is not None:
        with np.errstate(all="ignore"):
            I1, D1, _, _ = _pid_parts(form, Ts, T if T > 0 else 1.0, np.array([-1.0 + 0j], dtype=np.clongdouble))
        c_nyq = LD(Kc) * (LD(Kp) + LD(Ki) * I1 + (LD(Kd) * D1 if Kd != 0.0 else 0))  # (5-1)'s D is infinite at -1
        pf_.check_filter_noise(cx, where, c, form, Ts, Tf, complex(c_nyq[0]))
        Cfb = Cfb * pf_.filter_response(form, Ts, Tf, z)
    Cr = LD(Kc) * (LD(Kp) * LD(b) + LD(Ki) * I + LD(Kd) * LD(cw) * D)
    Sfb = -_ld_ss_response(ctrl.A, ctrl.By, ctrl.C, ctrl.Dy, z)
    Sr = _ld_ss_response(ctrl.A, ctrl.Br, ctrl.C, ctrl.Dr, z)
    for what, mine, theirs in (("feedback path Kc (Kp + Ki I + Kd D) vs -(y_m -> u) of state_space", Cfb, Sfb),
                               ("reference path Kc (Kp b + Ki I + Kd c D) vs r -> u of state_space", Cr, Sr)):
        d = float(np.max(np.abs(mine - theirs)) / np.max(np.abs(mine)))
        _record(f"pid {what.split(' ')[0]} path from parameters (max|diff|/max|C|)", 0.0, d, cx.name, where)
        if not d <= CONSISTENCY_RTOL:
            cx.fail(where, f"{what}, max|diff|/max|C|", d, 0.0, f"tol {CONSISTENCY_RTOL:g}")
    # --- explicit entries: feedthroughs, per-mode input weights
    cx.close(where, "Dr = Kc (Kp b + Kd g c)", Kc * (Kp * b + Kd * g * cw), ctrl.Dr, rtol=1e-12, atol=1e-12,
             stat="pid Dr")
    Finf = 1.0 if Tf is None else pf_.filter_feedthrough(form, Ts, Tf)
    cx.close(where, "Dy = -Kc (Kp + Kd g) F(inf)", -Kc * (Kp + Kd * g) * Finf, ctrl.Dy, rtol=1e-12, atol=1e-12,
             stat="pid Dy")
    if not ctrl.two_input and (b != 1.0 or cw != 1.0):
        cx.problem(where, f"error-driven realisation although b = {b!r}, c = {cw!r} (it realises b = c = 1)")
    if ctrl.m:
        lam, W = np.linalg.eig(ctrl.A.T)          # columns: left eigenvectors of A
        for i, l_ in enumerate(lam):
            w = W[:, i]
            wy, wr = complex(w @ ctrl.By), complex(w @ ctrl.Br)
            if abs(wy) <= 1e-14 * float(np.max(np.abs(ctrl.By)) + 1e-300):
                continue
            is_int = abs(l_ - 1.0) < 1e-9
            weight = 1.0 if is_int else cw
            ratio = -wr / wy
            if Tf is not None:  # a PID mode sees y_m through the filter: weight / F(lambda); a filter mode no r
                weight, is_f = pf_.mode_weight(form, Ts, Tf, l_, weight)
                if is_f:
                    if abs(ratio) > 1e-9:
                        cx.fail(where, f"reference weight of a measurement filter mode (eigenvalue {complex(l_):.6g})"
                                       ": -w Br / w By", ratio.real, 0.0, "the filter is on y_m only")
                    continue
            _record("pid per-mode reference weight (filter: c, integrator: 1)", weight, ratio.real, cx.name, where)
            if abs(ratio - weight) > 1e-9 * max(1.0, abs(weight)):
                cx.fail(where, f"reference weight of the {'integrator' if is_int else 'filter'} mode "
                               f"(eigenvalue {complex(l_):.6g}): -w Br / w By", ratio.real, weight,
                        "expected 1 (integral of r - y)" if is_int else "expected c (Br of the filter state = c)")
        # --- saturated mode
        fac = 1.0 - Ts * Ka * Kc * Ki
        cx.close(where, "saturated_mode_factor (= 1 - Ts Ka Kc Ki)", fac, c.get("saturated_mode_factor"),
                 rtol=1e-12, atol=1e-15, stat="saturated_mode_factor")
        if not 0.0 <= fac < 1.0:
            cx.fail(where, "saturated_mode_factor 1 - Ts Ka Kc Ki in [0, 1)", fac, c.get("saturated_mode_factor"))
        ev = np.linalg.eigvals(ctrl.A - np.outer(ctrl.Baw, ctrl.C))
        want = [fac] + ([pole] if ctrl.m > 1 else [])
        if Tf is not None:
            want = [fac] + ([pole] if ctrl.m > 3 else [])
            pf_.check_filter_poles(cx, where, ev, want, form, Ts, Tf)
        elif len(want) == ctrl.m:
            from scipy.optimize import linear_sum_assignment
            Dm = np.abs(np.asarray(ev)[:, None] - np.asarray(want, complex)[None, :])
            ii, jj = linear_sum_assignment(Dm)
            dd = float(np.max(Dm[ii, jj]))
            _record("pid saturated-mode eigenvalues (A - aw C) vs {factor, filter pole}", 0.0, dd, cx.name, where)
            if dd > 1e-9:
                cx.fail(where, "eigenvalues of A - anti_windup C (clamped controller) vs {1 - Ts Ka Kc Ki, filter "
                               "pole}", [complex(v) for v in ev], want, "tol 1e-9")
    elif c.get("saturated_mode_factor") is not None:
        cx.problem(where, "saturated_mode_factor given for a controller without states")


def _negative_real(ev) -> list:
    return [complex(v) for v in ev if abs(v.imag) <= 1e-9 * max(1.0, abs(v)) and v.real < -1e-12]


def _check_saturated_mode(cx: _Ctx, c: dict, ctrl: Controller, Ts: float) -> None:
    """LQR/MPC: the claimed saturated-mode eigenvalues, spectral radius and soundness, recomputed.

    LQR: with the applied voltage clamped, u - u_cmd = -(C_c xc + ...) feeds back through the
    anti-windup vector, so the controller's own dynamics are ``A_c - aw C_c``; its integrator entry
    of aw is -Ka, so ``1 - Ka Ki`` must be an eigenvalue.  MPC: the law's only dynamics that run on
    while the input is clamped are the observer's, error matrix ``A_obs (I - M C_obs)``
    (``controller.law.observer``).  Sound: Schur (radius < 1) and no negative real eigenvalue (no
    sign-alternating relaxation).  Eigenvalues are matched one to one (1e-6, the conditioning of
    eigenvalues of non-normal matrices of this size); radius to 1e-9.
    """
    kind = c.get("type")
    where = f"controller {kind} saturated mode"
    if kind == "mpc":
        law = c.get("law") or {}
        try:
            ob = law["observer"]
            Aa = np.atleast_2d(np.asarray(ob["A"], float))
            M = np.asarray(ob["M"], float).ravel()
            Ca = np.asarray(ob["C"], float).ravel()
        except (KeyError, TypeError, ValueError):
            cx.problem(where, "no law.observer to recompute the saturated mode from")
            return
        S = Aa @ (np.eye(Aa.shape[0]) - np.outer(M, Ca))
    else:
        S = ctrl.A - np.outer(ctrl.Baw, ctrl.C)
    ev = np.linalg.eigvals(S) if S.size else np.zeros(0, complex)
    rho = float(np.max(np.abs(ev))) if ev.size else 0.0
    neg = _negative_real(ev)
    sound = rho < 1.0 and not neg
    if "saturated_mode_eigenvalues" not in c:
        cx.problem(where, "saturated_mode_eigenvalues missing")
        return
    theirs = np.array([complex(number(p[0]), number(p[1])) for p in c["saturated_mode_eigenvalues"]])
    if len(theirs) != len(ev):
        cx.fail(where, "number of saturated_mode_eigenvalues", len(ev), len(theirs))
    else:
        from scipy.optimize import linear_sum_assignment
        Dm = np.abs(ev[:, None] - theirs[None, :])
        ii, jj = linear_sum_assignment(Dm)
        dd = float(np.max(Dm[ii, jj])) if len(ii) else 0.0
        _record("saturated_mode_eigenvalues (max distance after matching)", 0.0, dd, cx.name, where)
        if dd > 1e-6:
            cx.fail(where, "saturated_mode_eigenvalues (max distance after matching)", dd, 0.0, "tol 1e-6")
    cx.close(where, "saturated_mode_spectral_radius", rho, c.get("saturated_mode_spectral_radius"), rtol=1e-9,
             atol=1e-12, stat="saturated_mode_spectral_radius")
    if "saturated_mode_negative_real" in c:
        cneg = [complex(number(p[0]), number(p[1])) if isinstance(p, (list, tuple)) else complex(number(p), 0.0)
                for p in c["saturated_mode_negative_real"] or []]
        if len(cneg) != len(neg) or any(min((abs(a - b) for b in neg), default=math.inf) > 1e-6 for a in cneg):
            cx.fail(where, "saturated_mode_negative_real", neg, cneg)
    cx.equal(where, f"saturated_mode_sound (radius {rho:.6g} < 1 and no negative real eigenvalue)", sound,
             c.get("saturated_mode_sound"))
    if kind == "lqr" and c.get("Ka") is not None and c.get("Ki") is not None:
        relax = 1.0 - float(c["Ka"]) * float(c["Ki"])
        dmin = float(np.min(np.abs(ev - relax))) if ev.size else math.inf
        _record("lqr clamped-integrator relaxation 1 - Ka Ki vs nearest eigenvalue", 0.0, dmin, cx.name, where)
        if dmin > 1e-9 * max(1.0, abs(relax)):
            cx.fail(where, "1 - Ka Ki (clamped integrator, anti-windup entry -Ka) vs nearest eigenvalue of "
                           "A_c - aw C_c", relax, complex(ev[np.argmin(np.abs(ev - relax))]), "tol 1e-9")


OBSERVER_NOISE_KEYS = ("observer_poles_hz", "bandwidth_hz", "fastest_time_constant_s", "estimate_gain_dc",
                       "estimate_gain_nyquist", "feedback_gain_nyquist_V_per_unit")


def _observer_estimate(c: dict, ctrl: Controller, nominal: PlantModel, law: "MPCLaw | None"):
    """The observer of an LQR or MPC certificate: (error matrix, y_m -> y_hat at a point z) with the voltage held.

    Returns ``(Ao, est)`` or a text saying why the observer cannot be identified.

    * LQR, prediction form ``x_hat' = (A - L C) x_hat + B u + L y_m``, ``y_hat = C x_hat``: with the voltage
      clamped the controller runs ``A_c - aw C_c`` (:func:`_check_saturated_mode`); in it the first n states
      (``x_hat``, ``state_order``) form a block of their own, ``A - L C`` (the integrator's entries of ``A_c`` and
      of ``aw C_c`` cancel, so the upper right block must vanish).  By the determinant lemma
      ``det(zI - A + L C) = det(zI - A) (1 + C (zI - A)^-1 L)``, hence
      ``C (zI - A + L C)^-1 L = 1 - a(z) / det(zI - A + L C)``: a = det(zI - A) is the plant's denominator (the
      checker's plant from its file, computation delay included), whatever basis the design used.
    * MPC, current form on [x; d] (``law.observer``): ``xf = F xa + M y_m`` with ``F = I - M C_a``,
      ``xa' = A_a xf (+ B_a u)``, ``y_hat = C_a xf``, so y_m -> y_hat is ``C_a F (zI - A_a F)^-1 A_a M + C_a M``;
      ``A_a = [A 0; 0 1]`` and ``C_a = [C 1]`` are built here from the law's prediction model (checked against the
      plant by :func:`_mpc_setup`), M is the law's gain.
    """
    if c.get("type") == "mpc":
        n = law.n
        Aa = np.zeros((n + 1, n + 1))
        Aa[:n, :n] = law.A
        Aa[n, n] = 1.0
        Ca = np.concatenate([law.C, [1.0]])
        F = np.eye(n + 1) - np.outer(law.M, Ca)
        Ao, b, cf, d = Aa @ F, Aa @ law.M, Ca @ F, float(Ca @ law.M)

        def est(z: float) -> complex:
            try:
                return complex(cf @ np.linalg.solve(z * np.eye(n + 1) - Ao, b.astype(complex)) + d)
            except np.linalg.LinAlgError:  # an observer pole at z
                return complex(math.inf)
        return Ao, est
    n = ctrl.m - 2
    order = c.get("state_order")
    if not ctrl.two_input or n < 1 or (order is not None and not str(order).startswith("x_hat (n)")):
        return f"state_order {order!r} with {ctrl.m} states: no x_hat (n), z(k-1), r(k-1) to take the observer from"
    a = _trim(nominal.den)
    if a.size - 1 != n:
        return (f"the plant's order {a.size - 1} (its file, computation delay included) is not the {n} observer "
                f"states of state_order")
    S = ctrl.A - np.outer(ctrl.Baw, ctrl.C)
    off = float(np.max(np.abs(S[:n, n:])))
    if off > 1e-12 * max(1.0, float(np.max(np.abs(S)))):
        return (f"the x_hat block of A_c - aw C_c is not a block of its own (max |upper right| {off:.3g}): no "
                f"observer A - L C to take")
    Ao = S[:n, :n]
    a = a / a[0]

    def est(z: float) -> complex:
        ao = float(np.linalg.det(z * np.eye(n) - Ao))
        return complex(1.0 - float(np.polyval(a, z)) / ao) if ao != 0.0 else complex(math.inf)
    return Ao, est


def _check_observer_noise(cx: _Ctx, c: dict, ctrl: Controller, nominal: PlantModel, Ts: float,
                          law: "MPCLaw | None") -> None:
    """``controller.observer_noise`` of an LQR or MPC certificate, re-derived (certificates without it: nothing).

    * ``observer_poles_hz``: |ln p| / (2 pi Ts) of every eigenvalue p of the observer's error matrix
      (:func:`_observer_estimate`), Hz, compared as sorted multisets (a deadbeat pole, |p| <
      OBSERVER_DEADBEAT_POLE, accepts any value at least as fast as that bound); ``bandwidth_hz`` the fastest,
      ``fastest_time_constant_s`` = 1 / (2 pi bandwidth_hz);
    * ``estimate_gain_dc``, ``estimate_gain_nyquist``: |y_hat / y_m| at z = 1 and z = -1, voltage held;
    * ``feedback_gain_nyquist_V_per_unit``: |C_fb(-1)| of the certificate's num/den, the feedback path the
      checker's loop is judged with (tied to the realisation, and for an MPC to the checker's rebuild of the law,
      by :func:`_check_consistency`).  Not the realisation's value: num/den is a minimal realisation of it
      (python-control's minreal, cancellation tolerance 1e-9), and at Nyquist the two differ by up to ~3e-9
      relative (ipmc3-force-lqr), beyond OBSERVER_NOISE_RTOL.

    Each to OBSERVER_NOISE_RTOL (OBSERVER_NOISE_ATOL absolute).  A missing or unknown key is a problem.
    """
    rec = c.get("observer_noise")
    if rec is None:
        return  # written before the section (synth.lock: the same law either way)
    kind = c.get("type")
    where = f"controller {kind} observer_noise"
    if not isinstance(rec, dict):
        cx.problem(where, f"observer_noise is a {type(rec).__name__}, not a table")
        return
    missing = [k for k in OBSERVER_NOISE_KEYS if k not in rec]
    if missing:
        cx.problem(where, f"observer_noise lacks {missing}")
    extra = sorted(set(rec) - set(OBSERVER_NOISE_KEYS))
    if extra:
        cx.problem(where, f"observer_noise has keys the checker does not know (cannot verify them): {extra}")
    if kind == "mpc" and law is None:
        return  # _mpc_setup said why the law cannot be rebuilt
    got = _observer_estimate(c, ctrl, nominal, law)
    if isinstance(got, str):
        cx.problem(where, got)
        return
    Ao, est = got
    w = 2 * math.pi * Ts
    ev = np.linalg.eigvals(Ao)
    mine = sorted((abs(cmath.log(complex(p))) / w if p != 0 else math.inf, bool(abs(p) < OBSERVER_DEADBEAT_POLE))
                  for p in ev)
    hz = [h for h, _ in mine]
    tol = dict(rtol=OBSERVER_NOISE_RTOL, atol=OBSERVER_NOISE_ATOL)
    if "observer_poles_hz" in rec:
        try:
            theirs = sorted(number(v) for v in rec["observer_poles_hz"])
        except (TypeError, ValueError):
            cx.fail(where, "observer_noise.observer_poles_hz", hz, rec["observer_poles_hz"], "not a list of numbers")
            theirs = None
        if theirs is not None and len(theirs) != len(hz):
            cx.fail(where, "observer_noise.observer_poles_hz: number of observer poles", len(hz), len(theirs))
        elif theirs is not None:
            hz_db = -math.log(OBSERVER_DEADBEAT_POLE) / w
            hz = [t if db and t >= hz_db else h for (h, db), t in zip(mine, theirs)]
            if any(db for _, db in mine):
                cx.report.notes.append(f"{where}: {sum(db for _, db in mine)} deadbeat observer pole(s) (|p| < "
                                       f"{OBSERVER_DEADBEAT_POLE:g}): their frequency, rounding, accepted at >= "
                                       f"{hz_db:.4g} Hz")
            bad = []
            for i, (h, t) in enumerate(zip(hz, theirs)):
                _record("observer_noise.observer_poles_hz", h, t, cx.name, where)
                if not (h == t or math.isclose(h, t, rel_tol=tol["rtol"], abs_tol=tol["atol"])):
                    bad.append(i)
            if bad:
                cx.fail(where, "observer_noise.observer_poles_hz (sorted)", hz, theirs,
                        f"poles {bad} differ; tol rel {OBSERVER_NOISE_RTOL:g} abs {OBSERVER_NOISE_ATOL:g}")
    bw = max(hz) if hz else 0.0
    mine_rec = {"bandwidth_hz": bw, "fastest_time_constant_s": 1.0 / (2 * math.pi * bw) if bw > 0 else math.inf,
                "estimate_gain_dc": abs(est(1.0)), "estimate_gain_nyquist": abs(est(-1.0)),
                "feedback_gain_nyquist_V_per_unit": float(abs(polyresp(c["num"], c["den"], np.array([-1.0]))[0]))}
    for k, v in mine_rec.items():
        if k in rec:
            cx.close(where, f"observer_noise.{k}", v, rec[k], stat=f"observer_noise.{k}", **tol)


# ---------------------------------------------------------------------------------- scenarios
def _scenario_values(sc: ScenarioSpec, spec: SpecData, y, u, uc, Ts: float) -> dict:
    """Everything a scenario's metrics and requirements are made of, from a trajectory."""
    N = sc.N
    # "saturated": u <= u_min + 1e-9 V or u >= u_max - 1e-9 V (brief); the counts with the band
    # narrowed / widened by 1e-12 V bracket the samples whose classification is rounding
    at_limit = [(uu <= spec.u_min + SAT_BAND_V or uu >= spec.u_max - SAT_BAND_V) for uu in u]
    lo_b, hi_b = SAT_BAND_V - SAT_AMBIGUITY_V, SAT_BAND_V + SAT_AMBIGUITY_V
    n_in = sum(1 for uu in u if uu <= spec.u_min + lo_b or uu >= spec.u_max - lo_b)
    n_out = sum(1 for uu in u if uu <= spec.u_min + hi_b or uu >= spec.u_max - hi_b)
    k0 = sc.first_event_k
    err = [sc.r[k] - y[k] for k in range(k0, N)]
    vals = {"u_max_V": max(u), "u_min_V": min(u), "u_cmd_peak_V": max(abs(v) for v in uc),
            "saturated_fraction": sum(at_limit) / N, "saturated_time_s": sum(at_limit) * Ts,
            "saturated_fraction_lo": n_in / N, "saturated_time_s_lo": n_in * Ts,
            "saturated_fraction_hi": n_out / N, "saturated_time_s_hi": n_out * Ts,
            "tracking_error_max": max(abs(v) for v in err) if err else 0.0,
            "tracking_error_mean": float(np.mean(err)) if err else 0.0,
            "tracking_error_rms": float(np.sqrt(np.mean(np.square(err)))) if err else 0.0,
            "voltage": max(abs(v) for v in u), "commanded_voltage": max(abs(v) for v in uc),
            "u_within_limits": all(spec.u_min <= v <= spec.u_max for v in u),
            "any_saturated": any(at_limit)}
    steps = []
    if sc.step_metrics:
        for w in sc.windows:
            ka = w.k0 - 1 if w.k0 > 0 else w.k0
            if w.k1 - ka < 2:
                continue
            tau = [sc.t[k] - sc.t[w.k0] for k in range(ka, w.k1)]
            sm = step_metrics(tau, y[ka:w.k1], w.start, w.value, sc.limits.get("settling_band", 5.0))
            sm.update({"step": w.index, "at_s": sc.t[w.k0], "from": w.start, "to": w.value, "_tau": tau})
            steps.append(sm)
    vals["steps"] = steps
    return vals


STEP_FIELDS = ("overshoot_pct", "rise_time_s", "settling_time_s", "peak_time_s", "undershoot_pct", "final_value",
               "steady_state_error_pct", "window_s", "at_s", "from", "to")
SCEN_FIELDS = ("u_max_V", "u_min_V", "u_cmd_peak_V", "saturated_fraction", "saturated_time_s", "tracking_error_max",
               "tracking_error_mean", "tracking_error_rms")
SCEN_REQUIRED = ("saturated_time_s",)
REQ_LIMIT_KEY = {"overshoot": "overshoot_max", "undershoot": "undershoot_max", "rise_time": "rise_time_max", "settling_time": "settling_time_max",
                 "tracking_error": "tracking_error_max", "commanded_voltage": "commanded_voltage_max",
                 "saturated_time": "saturated_time_max"}
STEP_REQ_VALUE = {"overshoot": "overshoot_pct", "undershoot": "undershoot_pct", "rise_time": "rise_time_s", "settling_time": "settling_time_s"}


def _verdict(value: float, limit: float, kind: str) -> bool:
    if isinstance(value, float) and math.isnan(value):
        return False
    return bool(value <= limit) if kind == "max" else bool(value >= limit)


REQ_VALUE_KEY = {"tracking_error": "tracking_error_max", "commanded_voltage": "commanded_voltage",
                 "saturated_time": "saturated_time_s", "voltage": "voltage"}
# saturated: u within this of a limit (brief: 1e-9 V); classification ambiguity allowed: 1e-12 V
SAT_BAND_V = 1e-9
SAT_AMBIGUITY_V = 1e-12
PCT_KEYS = ("overshoot_pct", "undershoot_pct", "steady_state_error_pct")
# % of the step size: the 1e-9 absolute floor applies to the fraction of the step, i.e. 1e-7 %
ATOL_PCT = 1e-7


def _get(vals: dict, key: str, idx):
    if idx is None:
        return vals.get(key)
    for st in vals["steps"]:
        if st["step"] == idx:
            return st.get(key)
    return None


class _Judge:
    """Compares a scenario's quantities with the certificate.

    Default: RTOL / ATOL (ATOL_PCT for % of the step).  ``tol``: absolute tolerances per quantity
    (MPC loops: the two loops differ by the QP solutions' errors, see :func:`_mpc_metric_tolerances`).
    Every PID/LQR scenario, saturated or not, is compared at the default tolerance (the rounding
    ensemble fallback was removed: every saturated-mode factor is now in [0, 1) and no loop
    amplifies rounding, see :func:`_sensitivity`).
    """

    def __init__(self, cx: _Ctx, vals: dict, tol: dict | None = None):
        self.cx, self.vals, self.tol = cx, vals, tol or {}

    def check(self, where: str, what: str, key: str, idx, theirs, stat: str | None = None) -> bool:
        cx = self.cx
        mine = _get(self.vals, key, idx)
        t = self.tol.get((key, idx), self.tol.get(key))
        if t is not None:
            return cx.close(where, what, mine, theirs, rtol=0.0, atol=t, stat=stat)
        atol = ATOL_PCT if key in PCT_KEYS else ATOL
        if key in ("saturated_fraction", "saturated_time_s"):
            # a sample within 1e-12 V of the 1e-9 V band edge is classified by rounding: the value
            # must lie between the counts with the band narrowed and widened by 1e-12 V
            lo = float(_get(self.vals, key + "_lo", idx))
            hi = float(_get(self.vals, key + "_hi", idx))
            b = number(theirs)
            _record(stat or key, min(max(b, lo), hi), b, cx.name, where)
            if lo - atol <= b <= hi + atol:
                return True
            cx.fail(where, what, mine, theirs, f"outside [{lo!r}, {hi!r}] (band 1e-9 V -/+ 1e-12 V)")
            return False
        ok = math.isclose(float(mine), number(theirs), rel_tol=RTOL, abs_tol=atol) if \
            (math.isfinite(float(mine)) and math.isfinite(number(theirs))) else None
        if key == "peak_time_s" and ok is False and idx is not None:
            # a flat maximum (monotone approach to the final value) leaves the peak sample to rounding:
            # accept the certificate's peak if our response there is within 1e-9 of the step of our max
            st = next(x for x in self.vals["steps"] if x["step"] == idx)
            b = number(theirs)
            j = min(range(len(st["_tau"])), key=lambda i: abs(st["_tau"][i] - b))
            if abs(st["_tau"][j] - b) <= 1e-9 and max(st["_e"]) - st["_e"][j] <= 1e-9 * st["_S"]:
                _record("[flat maximum] " + (stat or key), float(mine), b, cx.name, where)
                return True
        return cx.close(where, what, mine, theirs, rtol=RTOL, atol=atol, stat=stat)


def _compare_scenario(cx: _Ctx, nm: str, sc: ScenarioSpec, spec: SpecData, pm: PlantModel, y, u, uc, cs: dict,
                      entailed, tol: dict | None = None, extra_reqs: dict | None = None,
                      unexcused: list | None = None) -> bool:
    """Compare one scenario's metrics and requirements; returns the checker's verdict of the scenario.

    ``tol`` maps a metric name (or ``(metric, step)``) to an absolute tolerance replacing the default
    RTOL/ATOL (used for MPC loops); ``extra_reqs`` adds expected requirements (MPC ``qp_failures``:
    name -> (value, limit, kind)).  ``entailed`` is the
    :class:`_Excuses` of the certificate (what its verified proofs excuse; anything else: none);
    every failed requirement without a valid excuse is appended to ``unexcused``.
    """
    vals = _scenario_values(sc, spec, y, u, uc, pm.Ts)
    J = _Judge(cx, vals, tol)
    met = cs.get("metrics") or {}
    for k in SCEN_FIELDS:
        if k in met:
            J.check(nm, f"metrics.{k}", k, None, met[k], stat=k)
        elif k in SCEN_REQUIRED:
            cx.problem(nm, f"metrics.{k} missing (every scenario must report it)")
    csteps = met.get("steps") or []
    if len(csteps) != len(vals["steps"]):
        cx.fail(nm, "number of steps", len(vals["steps"]), len(csteps))
    for ms, st in zip(vals["steps"], csteps):
        if "step" in st and not cx.equal(nm, "step index", ms["step"], st["step"]):
            continue
        for k in STEP_FIELDS:
            if k in st:
                J.check(nm, f"metrics.steps[{ms['step']}].{k}", k, ms["step"], st[k], stat=k)
        if st.get("settling_multiple") is not None and st.get("settling_lower_bound_s"):
            ts, lb = number(st.get("settling_time_s")), number(st["settling_lower_bound_s"])
            if math.isfinite(ts) and lb > 0:
                cx.close(nm, f"metrics.steps[{ms['step']}].settling_multiple (= settling / lower bound)", ts / lb,
                         st["settling_multiple"], stat="settling_multiple")
    # requirements the spec asks for: (name, step) -> (value, limit, kind, value key, step)
    exp = {}
    for ms in vals["steps"]:
        for rn, vk in STEP_REQ_VALUE.items():
            lim = sc.limits.get(REQ_LIMIT_KEY[rn])
            if lim is not None:
                exp[(rn, ms["step"])] = (ms[vk], lim, "max", vk, ms["step"])
    for rn in ("tracking_error", "commanded_voltage", "saturated_time"):
        lim = sc.limits.get(REQ_LIMIT_KEY[rn])
        if lim is not None:
            exp[(rn, None)] = (vals[REQ_VALUE_KEY[rn]], lim, "max", REQ_VALUE_KEY[rn], None)
    for key, (v, lim, kind) in (extra_reqs or {}).items():
        exp[key] = (v, lim, kind, None, None)
    seen = set()
    verdict = True
    base = sc.name
    exc = entailed if isinstance(entailed, _Excuses) else _Excuses()
    for rq in cs.get("requirements") or []:
        name, step = rq.get("name"), rq.get("step")
        key = (name, step)
        seen.add(key)
        where = nm if step is None else f"{nm} step {step}"
        if rq.get("slack") is not None and rq.get("value") is not None and rq.get("limit") is not None:
            v_, l_, s_ = number(rq["value"]), number(rq["limit"]), number(rq["slack"])
            if math.isfinite(v_) and math.isfinite(s_):
                sl = (l_ - v_) if rq.get("kind", "max") == "max" else (v_ - l_)
                cx.close(where, f"{name} slack (= limit - value)", sl, s_, rtol=1e-12, atol=1e-12, stat="slack")
        if rq.get("advisory"):
            continue  # wall-clock timings: information only; the verdict below is computed without them
        if name == "voltage":
            # older certificates: information (true saturation keeps u inside the limits)
            J.check(where, "voltage value (max |u|)", "voltage", None, rq.get("value"), stat="req voltage")
            cx.close(where, "voltage limit (actuator)", max(abs(spec.u_min), abs(spec.u_max)), rq.get("limit"),
                     rtol=0, atol=0)
            cx.equal(where, "voltage passed (u within the actuator limits)", vals["u_within_limits"], rq.get("passed"))
            verdict = verdict and vals["u_within_limits"]
            continue
        if key not in exp and name in ("commanded_voltage", "saturated_time"):
            # reported although the spec sets no limit: information; the value must still be right
            J.check(where, f"{name} value (information)", REQ_VALUE_KEY[name], None, rq.get("value"),
                    stat=f"req {name}")
            if rq.get("passed") is False:
                cx.problem(where, f"{name} has no limit in the spec but is marked failed (would affect the verdict)")
            continue
        if key not in exp:
            cx.problem(where, f"requirement {name!r} is not asked by the spec (or unknown to the checker): "
                              f"value {rq.get('value')!r}, limit {rq.get('limit')!r}")
            continue
        v, lim, kind, vk, vidx = exp[key]
        if vk is None:
            cx.close(where, f"{name} value", v, rq.get("value"), rtol=0, atol=0, stat=f"req {name}")
        else:
            J.check(where, f"{name} value", vk, vidx, rq.get("value"), stat=f"req {name}")
        cx.close(where, f"{name} limit (from the spec)", lim, rq.get("limit"), rtol=1e-12, atol=1e-15)
        cx.equal(where, f"{name} kind", kind, rq.get("kind"))
        mine_ok = _verdict(v, lim, kind)
        cx.equal(where, f"{name} passed (value {v!r} vs spec limit {lim!r})", mine_ok, rq.get("passed"))
        _judge_excuse(cx, where, exc, rq, base, pm.name, name, step, v, lim, mine_ok, unexcused)
        verdict = verdict and mine_ok
    for key in exp:
        if key not in seen:
            cx.problem(nm, f"certificate omits requirement {key[0]!r}" + (f" of step {key[1]}" if key[1] is not None
                                                                          else ""))
            ok_k = _verdict(exp[key][0], exp[key][1], exp[key][2])
            verdict = verdict and ok_k
            if not ok_k and unexcused is not None:
                unexcused.append(f"{nm}: {key[0]} (omitted)")
    if "passed" in cs:
        cx.equal(nm, "scenario passed", verdict, cs["passed"])
    return verdict


def _sensitivity(cx: _Ctx, nm: str, pm: PlantModel, ctrl: Controller, sc: ScenarioSpec, spec: SpecData, y,
                 u) -> float | None:
    """How much a saturated scenario's trajectory depends on rounding (diagnostic only).

    A loop that stays linear reproduces to ~1e-12; a saturated one could amplify rounding (switching
    in and out of saturation with a lightly damped or over-correcting mode).  One other exact
    realisation of the plant (controllable canonical form) is simulated and max |dy| / max |y| is
    recorded (``stats["realisation_spread"]`` and the diff summary).  It no longer changes the
    tolerance: with every saturated-mode factor in [0, 1) the spread is ~1e-14 and every scenario
    is compared at the tight default; above 1e-9 a note says so (a tight mismatch there may then be
    rounding, not a wrong certificate).  Returns the relative spread, None for unsaturated scenarios.
    """
    if getattr(sc, "amplitude", None) is not None:
        return None  # an amplitude check: its source's loop at another size (diagnostic only, saved for time)
    if not any((uu <= spec.u_min or uu >= spec.u_max) for uu in u):
        return None
    y1, _, _ = simulate_loop(pm, ctrl, sc.r, sc.d, sc.noise, spec.u_min, spec.u_max,
                             plant_ss=controllable_matrices(pm.num, pm.den))
    scale = max(max(abs(v) for v in y), 1e-300)
    dy = max(abs(a - b) for a, b in zip(y, y1)) / scale
    _record("[saturated scenarios] y, two plant realisations (max|dy|/max|y|)", 0.0, dy, cx.name, nm)
    cx.report.stats.setdefault("realisation_spread", []).append((nm, dy))
    if dy > 1e-9:
        cx.report.notes.append(f"{nm}: saturated loop amplifies rounding: two exact plant realisations differ by "
                               f"{dy:.3g} of max |y| (compared at the tight tolerance all the same)")
    return dy


def _stepinfo_cross_check(cx: _Ctx, nm: str, sc: ScenarioSpec, spec: SpecData, pm: PlantModel, ctrl: Controller,
                          y, u) -> None:
    """First step of an unsaturated scenario vs ``control.step_info`` on the linear closed loop.

    step_info uses the samples without interpolation: its rise time is a difference of two sample
    times (each within one Ts of our interpolated crossing) and its settling time is the sample after
    the last one outside the band (ours is interpolated between those two samples), so both agree
    to within one sample Ts; overshoot and undershoot come from the same samples and agree to RTOL.
    The spec's band is passed as SettlingTimeThreshold (python-control defaults to 2 %).
    """
    if getattr(sc, "amplitude", None) is not None:
        return  # an amplitude check: a linear step's percentages do not depend on its size (its source's are checked)
    import control
    if not sc.step_metrics or not sc.windows or any(v != 0 for v in sc.d) or any(v != 0 for v in sc.noise):
        return
    if any((uu <= spec.u_min or uu >= spec.u_max) for uu in u):
        return
    w = sc.windows[0]
    if w.start != 0.0 or w.k0 > sc.first_event_k:
        return
    A, B, C, D = closed_loop_matrices(pm, ctrl)
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1:
        return
    sys_cl = control.ss(A, B.reshape(-1, 1), C.reshape(1, -1), D, pm.Ts)
    T = np.arange(w.k1 - w.k0) * pm.Ts
    band = sc.limits.get("settling_band", 5.0)
    info = control.step_info(sys_cl, T, final_output=1.0, SettlingTimeThreshold=band / 100.0)
    ka = w.k0 - 1 if w.k0 > 0 else w.k0
    tau = [sc.t[k] - sc.t[w.k0] for k in range(ka, w.k1)]
    ours = step_metrics(tau, y[ka:w.k1], w.start, w.value, band)
    where = f"{nm} step 0 vs control.step_info"
    # % of the step: the 1e-9 absolute floor applies to the fraction of the step (ATOL_PCT = 1e-7 %), as
    # for the certificate's own % metrics
    cx.close(where, "overshoot_pct", ours["overshoot_pct"], info["Overshoot"], atol=ATOL_PCT,
             stat="step_info overshoot")
    cx.close(where, "undershoot_pct", ours["undershoot_pct"], info["Undershoot"], atol=ATOL_PCT,
             stat="step_info undershoot")
    for k, pk in (("rise_time_s", "RiseTime"), ("settling_time_s", "SettlingTime")):
        a, b = ours[k], info[pk]
        if math.isfinite(a) and math.isfinite(b):
            _record(f"step_info {k}", a, b, cx.name, nm)
            if abs(a - b) > pm.Ts + 1e-9:
                cx.fail(where, k, a, b, "must agree to one sample Ts")


class _Excuses:
    """What the certificate's proofs, as re-derived by the checker, excuse.

    ``reach``: (scenario, plant, requirement, step or None) entailed by an unreachable level
    (:func:`_reachability`); ``settle``: (scenario, plant, step) -> limit (s) of a settling-time
    requirement the checker's own LP proves impossible (:func:`settling_lp`); ``verified``: the proof
    kinds the checker confirmed.
    """

    KINDS = ("steady_state_reachability", "settling_time_physical_limit")

    def __init__(self):
        self.reach: set = set()
        self.settle: dict = {}
        self.verified: set = set()

    def why_not(self, kind: str, scen: str, plant: str, name: str, step, limit: float) -> str | None:
        """None if ``kind`` excuses this failed requirement, else the reason it does not."""
        if kind == "steady_state_reachability":
            if "steady_state_reachability" not in self.verified:
                return "the checker finds no unreachable reference level listed in the diagnosis"
            if (scen, plant, name, step) in self.reach:
                return None
            return ("no unreachable level entails it (only the step metrics of steps to or from an unreachable "
                    "level and that scenario's tracking_error / commanded_voltage / saturated_time)")
        if kind == "settling_time_physical_limit":
            if name != "settling_time" or step is None:
                return "a settling-time proof excuses only the settling_time of the step it is about"
            lim = self.settle.get((scen, plant, step))
            if lim is None:
                return "the checker's LP verified no settling proof of this step"
            if not math.isclose(lim, limit, rel_tol=1e-12, abs_tol=1e-15):
                return f"the verified proof is for a limit of {lim!r} s, not {limit!r} s"
            return None
        return f"{kind!r} is not a proof kind the checker knows"

    def any_valid(self, scen: str, plant: str, name: str, step, limit: float):
        """The first proof kind that would excuse this failed requirement, or None."""
        for kind in self.KINDS:
            if self.why_not(kind, scen, plant, name, step, limit) is None:
                return kind
        return None


def _judge_excuse(cx: _Ctx, where: str, exc: _Excuses, rq: dict, scen: str, plant: str, name: str, step, value,
                  limit: float, mine_ok: bool, unexcused: list | None) -> None:
    """Check a requirement entry's ``excused_by`` against the checker's proofs; collect unexcused failures."""
    ex = rq.get("excused_by")
    excused = False
    if ex is not None:
        if mine_ok:
            cx.problem(where, f"{name} passes ({value!r} vs limit {limit!r}) but carries excused_by {ex!r}: only a "
                              "failed requirement can be excused")
        else:
            reason = exc.why_not(str(ex), scen, plant, name, step, limit)
            if reason is None:
                excused = True
            else:
                cx.problem(where, f"{name} fails ({value!r} vs limit {limit!r}) and is excused_by {ex!r}, but "
                                  f"{reason}")
    elif not mine_ok:
        kind = exc.any_valid(scen, plant, name, step, limit)
        if kind is not None:
            cx.problem(where, f"{name} fails and {kind} entails it, but the certificate does not say excused_by")
    if not mine_ok and not excused and unexcused is not None:
        unexcused.append(f"{where}: {name} = {value!r} (limit {limit!r})")


def settling_lp(plant: PlantModel, start: float, value: float, band_pct: float, limit_s: float, u_min: float,
                u_max: float, hold_s: float = 1.0, window_s: float = math.inf) -> dict:
    """Can any input within the limits settle a step into the band by ``limit_s``?  (the checker's own LP)

    The plant rests at ``start`` (input ``u0 = start / K``, K its DC gain) and the step to ``value`` is
    applied at tau = 0.  With the impulse response (Markov parameters) h_0 = Dp, h_j = Cp Ap^(j-1) Bp
    of the plant's observable form, the output is ``y_j = start + sum_{i<=j} h_(j-i) du_i`` (condensed
    form y = y0 + T du), ``du_i = u_i - u0`` in ``[u_min - u0, u_max - u0]``.  A settling time <= limit
    (README: last sample outside the band, interpolated towards the next one, so it is >= that
    sample's time) requires ``|y_j - value| <= band`` at every sample with ``tau_j = j Ts >= limit_s``;
    the LP imposes that from ``j0 = ceil(limit_s / Ts)`` to ``j0 + hold_s / Ts`` (capped at the step's
    window).  That is a relaxation of settling (fewer constraints), so its infeasibility proves that
    no input within the limits settles the step by the limit.

    Two LPs (scipy.optimize.linprog, HiGHS): the feasibility LP (status 2 = infeasible) and the
    minimum-violation LP ``min t  s.t.  |y_j - value| <= band + t, t >= 0``.  For *any* multipliers
    lambda+/- >= 0 of its two row families, summing the rows gives
    ``t >= (min_box w'du - lambda+'a - lambda-'b) / sum(lambda)``, ``w = T'(lambda+ - lambda-)``,
    ``a_j = value + band - start``, ``b_j = start - value + band``; the minimum over the input box is
    exact.  With the solver's duals as lambda, a bound above its own rounding estimate proves
    infeasibility without trusting the solver's status.

    Returns
    -------
    dict
        ``proven`` (the dual bound is verified > 0), ``feasibility_status`` (linprog status of the
        feasibility LP: 0 feasible, 2 infeasible), ``min_violation`` (optimal t, output unit),
        ``dual_bound`` (the verified lower bound on t), ``rounding`` (its error estimate), ``j0``, ``J``
        (first and last constrained sample), ``u0`` (V), and ``reason`` when nothing could be proven.
    """
    from scipy.optimize import linprog
    Ts = plant.Ts
    K = plant.dc_gain
    u0 = start / K if start != 0.0 else 0.0
    out = {"proven": False, "feasibility_status": None, "min_violation": math.nan, "dual_bound": -math.inf,
           "rounding": math.nan, "j0": None, "J": None, "u0": u0}
    if not math.isfinite(u0) or not (u_min <= u0 <= u_max):
        out["reason"] = "the level before the step is no steady state within the limits"
        return out
    j0 = math.ceil(limit_s / Ts - 1e-9)
    while j0 * Ts < limit_s * (1 - 1e-12):
        j0 += 1
    J = j0 + round(hold_s / Ts)
    if math.isfinite(window_s):
        J = min(J, math.floor(window_s / Ts + 1e-9))
    out["j0"], out["J"] = j0, J
    if J < j0:
        out["reason"] = "no sample of the window lies at or after the limit"
        return out
    Ap, Bp, Cp, Dp = observable_matrices(plant.num, plant.den)
    h = np.zeros(J + 1)
    h[0] = Dp
    x = Bp.copy()
    for j in range(1, J + 1):
        if x.size:
            h[j] = float(Cp @ x)
            x = Ap @ x
    rows = np.arange(j0, J + 1)
    T = np.zeros((rows.size, J + 1))
    for r_, j in enumerate(rows):
        T[r_, :j + 1] = h[j::-1]
    band = band_pct / 100.0 * abs(value - start)
    a = np.full(rows.size, value + band - start)
    b = np.full(rows.size, start - value + band)
    lo, hi = u_min - u0, u_max - u0
    bounds = [(lo, hi)] * (J + 1)
    feas = linprog(np.zeros(J + 1), A_ub=np.vstack([T, -T]), b_ub=np.concatenate([a, b]), bounds=bounds,
                   method="highs")
    out["feasibility_status"] = int(feas.status)
    col = -np.ones((rows.size, 1))
    A_v = np.vstack([np.hstack([T, col]), np.hstack([-T, col])])
    c = np.zeros(J + 2)
    c[-1] = 1.0
    res = linprog(c, A_ub=A_v, b_ub=np.concatenate([a, b]), bounds=bounds + [(0.0, None)], method="highs")
    if res.status != 0:
        out["reason"] = f"minimum-violation LP status {res.status}: {res.message}"
        return out
    out["min_violation"] = float(res.fun)
    lam = np.maximum(-np.asarray(res.ineqlin.marginals, float), 0.0)
    lp_, lm_ = lam[:rows.size], lam[rows.size:]
    tot = float(np.sum(lam))
    if tot > 0:
        w = T.T @ (lp_ - lm_)
        box = float(np.sum(np.minimum(w * lo, w * hi)))
        bound = (box - float(lp_ @ a) - float(lm_ @ b)) / tot
        umag = max(abs(lo), abs(hi))
        mag = (float(np.abs(T).T @ (lp_ + lm_) @ np.full(J + 1, umag)) + float(lp_ @ np.abs(a))
               + float(lm_ @ np.abs(b)))
        rnd = 4 * (J + 2) * 2.220446049250313e-16 * mag / tot
        out["dual_bound"], out["rounding"] = bound, rnd
        out["proven"] = bool(bound > rnd)
    if not out["proven"]:
        out["reason"] = "the dual bound does not exceed its rounding"
    return out


def _settling_proofs(cx: _Ctx, cert: dict, spec: SpecData, named: list, exc: _Excuses) -> None:
    """Re-derive every ``settling_time_physical_limit`` diagnosis with the checker's own LP."""
    diag = [d for d in cert.get("diagnosis") or [] if d.get("requirement") == "settling_time_physical_limit"]
    if not diag:
        return
    by_name = {m.name: m for m in named}
    scen = {sc.name: sc for sc in spec.scenarios}
    entries = {e.get("key"): e for e in ((cert.get("verification") or {}).get("physical_limit") or {})
               .get("entries") or [] if isinstance(e, dict)}
    all_ok = True
    for d in diag:
        where = f"{d.get('scenario')} step {d.get('step')} settling proof"
        sc = scen.get(d.get("scenario"))
        pm = by_name.get(d.get("plant")) if d.get("plant") is not None else (named[0] if len(named) == 1 else None)
        if sc is None or pm is None:
            cx.problem(where, f"diagnosis names an unknown scenario/plant ({d.get('scenario')!r}, {d.get('plant')!r})")
            all_ok = False
            continue
        try:
            step = int(d.get("step"))
            w = next(w for w in sc.windows if w.index == step)
        except (TypeError, ValueError, StopIteration):
            cx.problem(where, f"diagnosis names step {d.get('step')!r}, which the scenario does not have")
            all_ok = False
            continue
        if d.get("from") is not None:
            cx.close(where, "from", w.start, d.get("from"), rtol=1e-12, atol=1e-15)
        if d.get("to") is not None:
            cx.close(where, "to", w.value, d.get("to"), rtol=1e-12, atol=1e-15)
        lim = sc.limits.get("settling_time_max")
        if lim is None:
            cx.problem(where, "the spec sets no settling_time_max for this scenario")
            all_ok = False
            continue
        cx.close(where, "limit_s (spec settling_time_max)", lim, d.get("limit_s"), rtol=1e-12, atol=1e-15)
        band = sc.limits.get("settling_band", 5.0)
        r = settling_lp(pm, w.start, w.value, band, lim, spec.u_min, spec.u_max,
                        window_s=sc.t[w.k1 - 1] - sc.t[w.k0])
        cx.report.stats.setdefault("settling_lp", []).append((where, r))
        e = entries.get(d.get("key"))
        if e is not None and e.get("settling_impossible") is not True:
            cx.problem(where, "the physical_limit entry this proof refers to does not say settling_impossible")
        if r["proven"]:
            exc.settle[(sc.name, pm.name, step)] = lim
            cx.report.notes.append(f"{where}: the checker's LP proves it (feasibility LP status "
                                   f"{r['feasibility_status']}; minimum violation {r['min_violation']:.4g} "
                                   f"{pm.output_unit}, verified dual bound {r['dual_bound']:.4g} > rounding "
                                   f"{r['rounding']:.2g}; samples {r['j0']}..{r['J']} after the step)")
        elif r["feasibility_status"] == 2:
            exc.settle[(sc.name, pm.name, step)] = lim
            cx.report.notes.append(f"{where}: the checker's feasibility LP is infeasible (HiGHS status 2); the dual "
                                   f"bound {r['dual_bound']:.4g} is not above its rounding {r['rounding']:.2g}")
        else:
            all_ok = False
            cx.problem(where, f"the checker's LP finds an input within [{spec.u_min}, {spec.u_max}] V that settles "
                              f"{w.start!r} -> {w.value!r} {pm.output_unit} into the {band!r} % band by {lim!r} s "
                              f"(feasibility status {r['feasibility_status']}, minimum violation "
                              f"{r['min_violation']!r}{'; ' + r['reason'] if r.get('reason') else ''}): "
                              "the proof does not hold")
    if all_ok:
        exc.verified.add("settling_time_physical_limit")


def _reachability(cx: _Ctx, cert: dict, spec: SpecData, named: list) -> _Excuses:
    """Check the steady-state reachability diagnosis; return the requirements it entails.

    A stable plant with DC gain K holds a constant output y only with u = y / K, so the reachable
    range is [min, max] of (K u_min, K u_max).  Every reference level outside it must be diagnosed
    with the voltage it needs (level / K) and the largest reachable value in its direction.  The
    proof entails the failure of the step metrics of the steps to and from that level and of the
    scenario's tracking error / commanded voltage / saturated time; nothing else.

    Returns
    -------
    _Excuses
        With ``reach`` filled and ``"steady_state_reachability"`` in ``verified`` when the diagnosis
        lists an unreachable level the checker finds.
    """
    diag = [d for d in cert.get("diagnosis") or [] if d.get("requirement") == "steady_state_reachability"]
    entailed = _Excuses()
    found = []
    multi = len(named) > 1
    for pm in named:
        K = pm.dc_gain
        lo, hi = sorted((K * spec.u_min, K * spec.u_max))
        for sc in spec.scenarios:
            for at, value, ramp in sc.events:
                if lo - 1e-12 <= value <= hi + 1e-12:
                    continue
                found.append((sc.name, pm.name, value))
                need = value / K if K != 0 else math.inf
                reach = hi if value > 0 else lo
                match = [d for d in diag if d.get("scenario") == sc.name and
                         (not multi or d.get("plant") in (None, pm.name)) and
                         math.isclose(number(d.get("reference")), value, rel_tol=1e-9, abs_tol=1e-15)]
                where = f"{sc.name} reachability on {pm.name}"
                if not match:
                    cx.problem(where, f"level {value!r} {pm.output_unit} needs {need!r} V, outside "
                                      f"[{spec.u_min}, {spec.u_max}] V, but the diagnosis does not list it")
                    continue
                d = match[0]
                entailed.verified.add("steady_state_reachability")
                cx.close(where, "voltage_needed_V", need, d.get("voltage_needed_V"), rtol=1e-9, atol=1e-12)
                cx.close(where, "largest_reachable", reach, d.get("largest_reachable"), rtol=1e-9, atol=1e-15)
                if d.get("unit") is not None:
                    cx.equal(where, "unit", pm.output_unit, d.get("unit"))
                if d.get("dc_gain") is not None:
                    cx.close(where, "dc_gain", K, d.get("dc_gain"), rtol=1e-9, atol=1e-15)
                for w in sc.windows:
                    if w.value == value or w.start == value:      # a step to or from the unreachable level
                        for rn in STEP_REQ_VALUE:
                            entailed.reach.add((sc.name, pm.name, rn, w.index))
                for rn in ("tracking_error", "commanded_voltage", "saturated_time"):
                    entailed.reach.add((sc.name, pm.name, rn, None))
    for d in diag:
        if not any(s_ == d.get("scenario") and math.isclose(number(d.get("reference")), v, rel_tol=1e-9,
                                                            abs_tol=1e-15) for s_, _, v in found):
            cx.problem(f"{d.get('scenario')} reachability", f"diagnosis lists level {d.get('reference')!r} that the "
                                                            "checker finds reachable")
    if found and cert.get("passed"):
        cx.problem("reachability", "unreachable reference levels, yet the certificate passes")
    return entailed


# ---------------------------------------------------------------------------------- loop
def loop_requirements(pm: PlantModel, ctrl: Controller, c: dict, spec: SpecData, need_margins: bool = True) -> tuple:
    """The loop requirements a spec asks of one plant, by their definitions (README).

    * ``closed_loop_stable``: max |pole| of the linear closed loop (plant and controller states) < 1;
    * ``phase_margin`` (min): smallest |PM| over every gain crossover; fails if the loop is unstable;
    * ``gain_margin`` (min): |GM| in dB at the phase crossover of smallest |GM|; fails if unstable;
    * ``peak_sensitivity`` (max, dimensionless): Ms = max over (0, Nyquist] of |1/(1 + L)|, L = C_fb G
      (:func:`loop_margins`); fails if the loop is unstable;
    * ``crossover`` (max, Hz): the highest frequency in (0, Nyquist] at which |L| >= 1 (the last gain
      crossover, Nyquist when |L(-1)| >= 1, 0 when |L| < 1 everywhere); a property of |L| alone;
    * ``zero_steady_state_error`` (max, %): |1 - T(1)| * 100 with the limit SSE_RESOLUTION_PCT (1e-6 %,
      the resolution: |1 - T(1)| is a rounding residue for a loop with integral action); fails if
      unstable.

    Parameters
    ----------
    pm : PlantModel
    ctrl : Controller
        Realisation (for the closed-loop matrices).
    c : dict
        ``controller`` of the certificate (``num``/``den`` of the feedback path, for L).
    spec : SpecData
    need_margins : bool
        Compute the margins even if the spec asks no frequency requirement.

    Returns
    -------
    reqs : dict
        name -> (value, limit, kind, passed), in the order above.
    mg : dict or None
        :func:`loop_margins` of L (None if not computed).
    numL, denL : ndarray
        L = C_fb G.
    """
    A, B, C, D = closed_loop_matrices(pm, ctrl)
    eig = np.linalg.eigvals(A) if A.size else np.zeros(0)
    pmax = float(np.max(np.abs(eig))) if eig.size else 0.0
    stable = pmax < 1.0
    numL = np.polymul(np.asarray(c["num"], float), np.asarray(pm.num, float))
    denL = np.polymul(np.asarray(c["den"], float), np.asarray(pm.den, float))
    lim = spec.limits
    mg = None
    if need_margins or any(lim.get(k) is not None for k, _ in LOOP_REQ_KEYS.values()):
        # L = C G evaluated factor by factor (loop_margins, ``parts``)
        mg = loop_margins(numL, denL, pm.Ts, pm.band_hz, parts=((c["num"], c["den"]), (pm.num, pm.den)))
    reqs = {"closed_loop_stable": (pmax, 1.0, "max", stable)}
    if lim.get("phase_margin_min") is not None:
        v = mg["min_abs_phase_margin_deg"]
        reqs["phase_margin"] = (v, lim["phase_margin_min"], "min", bool(stable and v >= lim["phase_margin_min"]))
    if lim.get("gain_margin_min") is not None:
        gm = mg["gain_margin_db"]
        v = abs(gm) if gm is not None else math.inf
        reqs["gain_margin"] = (v, lim["gain_margin_min"], "min", bool(stable and v >= lim["gain_margin_min"]))
    if lim.get("peak_sensitivity_max") is not None:
        v = mg["peak_sensitivity"]
        reqs["peak_sensitivity"] = (v, lim["peak_sensitivity_max"], "max",
                                    bool(stable and v <= lim["peak_sensitivity_max"]))
    if lim.get("crossover_max") is not None:
        v = mg["loop_gain_top_hz"]
        reqs["crossover"] = (v, lim["crossover_max"], "max", bool(v <= lim["crossover_max"]))
    reqs.update(loop_peaks.requirements(pm, c, lim, stable))   # Mt, disk margin, noise gain, max |W T|
    if lim.get("zero_steady_state_error"):
        if stable:
            T1 = float(C @ np.linalg.solve(np.eye(A.shape[0]) - A, B) + D)
            sse = abs(1.0 - T1) * 100.0
        else:
            sse = math.inf
        reqs["zero_steady_state_error"] = (sse, SSE_RESOLUTION_PCT, "max", bool(stable and sse <= SSE_RESOLUTION_PCT))
    return reqs, mg, numL, denL


def _check_loop(cx: _Ctx, pm: PlantModel, ctrl: Controller, c: dict, spec: SpecData, freq: dict, freq_reqs: list,
                multi: bool, is_nominal: bool, member: dict | None, unexcused: list | None = None) -> bool:
    where = f"loop@{pm.name}" if multi else "loop"
    reqs, mg, numL, denL = loop_requirements(pm, ctrl, c, spec)
    stable = reqs["closed_loop_stable"][3]
    # cross-check with python-control
    _margins_cross_check(cx, where, numL, denL, pm.Ts, mg)
    pk = mg["loop_gain_peak_below_one"]
    cx.report.stats.setdefault("loop_gain_peak_below_one", []).append((where, pk, mg["loop_gain_top_hz"]))
    if "crossover" in reqs and reqs["crossover"][3] and pk > 0.99:
        cx.report.notes.append(f"{where}: crossover requirement met with |L| reaching {pk:.6f} above the last gain "
                               f"crossover ({mg['loop_gain_top_hz']:.6g} Hz): a gain increase by "
                               f"{(1 / pk - 1) * 100:.3g} % moves the top of |L| >= 1 up there")
    mine_reqs = [r for r in freq_reqs if (not multi) or r.get("plant") == pm.name]
    seen = set()
    ok = True
    for r in mine_reqs:
        nm = r.get("name")
        seen.add(nm)
        if nm not in reqs:
            cx.problem(where, f"frequency requirement {nm!r} is not asked by the spec")
            continue
        v, lim, kind, passed = reqs[nm]
        if nm == "zero_steady_state_error":
            # |1 - T(1)| is a rounding residue (exactly 0 for a loop with integral action); its value
            # is not reproducible beyond the conditioning of (I - A_cl), so the values must agree to the
            # requirement's own resolution, 1e-6 %, and both verdicts must be the same.
            cx.close(where, "zero_steady_state_error value (|1 - T(1)| %)", v, r.get("value"), rtol=0, atol=1e-6,
                     stat="zero_steady_state_error %")
        elif nm == "closed_loop_stable":
            cx.close(where, "closed_loop_stable value (max |pole|)", v, r.get("value"), stat="max |pole|")
        elif nm == "peak_sensitivity":
            cx.close(where, "peak_sensitivity value (Ms = max |1/(1 + L)|)", v, r.get("value"),
                     stat="req peak_sensitivity (Ms)")
        elif nm == "crossover":
            cx.close(where, "crossover value (highest f with |L| >= 1, Hz)", v, r.get("value"),
                     stat="req crossover (Hz)")
        else:
            cx.close(where, f"{nm} value", v, r.get("value"), stat=f"req {nm}")
        cx.close(where, f"{nm} limit (from the spec)", lim, r.get("limit"), rtol=1e-12, atol=1e-15)
        if r.get("kind") is not None:
            cx.equal(where, f"{nm} kind", kind, r.get("kind"))
        if r.get("slack") is not None and r.get("value") is not None and r.get("limit") is not None:
            v_, l_, s_ = number(r["value"]), number(r["limit"]), number(r["slack"])
            if math.isfinite(v_) and math.isfinite(s_):
                cx.close(where, f"{nm} slack (= limit - value, or value - limit for a minimum)",
                         (l_ - v_) if kind == "max" else (v_ - l_), s_, rtol=1e-12, atol=1e-12, stat="slack")
        cx.equal(where, f"{nm} passed (value {v!r}, limit {lim!r})", passed, r.get("passed"))
        if r.get("excused_by") is not None:
            cx.problem(where, f"{nm} carries excused_by {r.get('excused_by')!r}: no proof excuses a loop requirement")
        if not passed and unexcused is not None:
            unexcused.append(f"{where}: {nm} = {v!r} (limit {lim!r})")
        ok = ok and passed
    for nm in reqs:
        if nm not in seen:
            cx.problem(where, f"certificate omits frequency requirement {nm!r}")
            ok = ok and reqs[nm][3]
            if not reqs[nm][3] and unexcused is not None:
                unexcused.append(f"{where}: {nm} (omitted)")
    if is_nominal:
        _compare_margins(cx, where, mg, freq)
        loop_peaks.compare(cx, where, pm, c, freq, spec.limits)
        if "stable" in freq:
            cx.equal(where, "stable", stable, freq["stable"])
        if freq.get("closed_loop_poles"):
            _compare_poles(cx, where, numL, denL, freq["closed_loop_poles"])
    if member is not None:
        _compare_margins(cx, where, mg, member, keys=("crossovers", "min_abs_phase_margin_deg", "gain_crossover_hz",
                                                      "peak_sensitivity", "peak_sensitivity_hz", "loop_gain_top_hz",
                                                      "phase_crossovers", "gain_margin_db", "phase_margin_deg"))
        loop_peaks.compare(cx, where, pm, c, member, spec.limits)
        if "stable" in member:
            cx.equal(where, "member stable", stable, member["stable"])
    return ok


def _compare_margins(cx: _Ctx, where: str, mg: dict, cf: dict, keys=None) -> None:
    keys = keys or ("crossovers", "phase_crossovers", "phase_margin_deg", "gain_crossover_hz", "gain_margin_db",
                    "phase_crossover_hz", "min_abs_phase_margin_deg", "out_of_band_crossovers", "peak_sensitivity",
                    "peak_sensitivity_hz", "disk_gain_margin", "disk_phase_margin_deg", "loop_gain_top_hz",
                    "sensitivity_disk_gain_range", "sensitivity_disk_phase_margin_deg")  # the Ms pair, old or new name
    for k in keys:
        if k not in cf:
            continue
        if k == "crossovers":
            mine, theirs = mg["crossovers"], cf[k] or []
            if len(mine) != len(theirs):
                cx.fail(where, "gain crossovers (Hz, PM deg)",
                        [(round(x["hz"], 6), round(x["phase_margin_deg"], 4)) for x in mine],
                        [(round(number(x["hz"]), 6), round(number(x["phase_margin_deg"]), 4)) for x in theirs])
                continue
            for i, (a, b) in enumerate(zip(mine, theirs)):
                cx.close(where, f"crossovers[{i}].hz", a["hz"], b["hz"], stat="crossover hz")
                # the phase at a refined root is determined to ~1e-10 deg; 1e-6 deg absolute
                cx.close(where, f"crossovers[{i}].phase_margin_deg", a["phase_margin_deg"], b["phase_margin_deg"],
                         rtol=0, atol=1e-6, stat="crossover PM deg")
                if "in_band" in b:
                    cx.equal(where, f"crossovers[{i}].in_band", a["in_band"], b["in_band"])
        elif k == "phase_crossovers":
            mine, theirs = mg["phase_crossovers"], cf[k] or []
            if len(mine) != len(theirs):
                cx.fail(where, "phase crossovers (Hz, GM dB)",
                        [(round(x["hz"], 6), round(x["gain_margin_db"], 4)) for x in mine],
                        [(round(number(x["hz"]), 6), round(number(x["gain_margin_db"]), 4)) for x in theirs])
                continue
            for i, (a, b) in enumerate(zip(mine, theirs)):
                cx.close(where, f"phase_crossovers[{i}].hz", a["hz"], b["hz"], stat="phase crossover hz")
                cx.close(where, f"phase_crossovers[{i}].gain_margin_db", a["gain_margin_db"], b["gain_margin_db"],
                         rtol=0, atol=1e-6, stat="phase crossover GM dB")
        elif k in ("disk_gain_margin", "disk_phase_margin_deg", "sensitivity_disk_gain_range",
                   "sensitivity_disk_phase_margin_deg"):
            ms = mg["peak_sensitivity"]
            if k in ("disk_gain_margin", "sensitivity_disk_gain_range"):
                mine = [ms / (ms + 1), (ms / (ms - 1)) if ms > 1 else math.inf]
                for i in range(2):
                    cx.close(where, f"{k}[{i}]", mine[i], cf[k][i], stat=k)
            else:
                mine = math.degrees(2 * math.asin(min(1.0, 1 / (2 * ms)))) if ms > 0.5 else 180.0
                cx.close(where, k, mine, cf[k], stat=k)
        elif k == "peak_sensitivity_hz":
            # the location of a smooth maximum is determined only to ~sqrt(value tolerance): at a
            # maximum |S|(f) ~ Ms (1 - c (f - f0)^2), so a 1e-12 relative value tolerance leaves ~1e-6
            # relative in f; allow 1e-4 relative
            cx.close(where, k, mg[k], cf[k], rtol=1e-4, atol=1e-9, stat=k)
        elif k == "out_of_band_crossovers":
            cx.equal(where, k, mg[k], cf[k])
        else:
            a, b = mg[k], cf[k]
            if a is None or b is None:
                cx.equal(where, k, a, b)
            else:
                if k in ("phase_margin_deg", "gain_margin_db", "min_abs_phase_margin_deg"):
                    cx.close(where, k, a, b, rtol=0, atol=1e-6, stat=k)
                else:
                    cx.close(where, k, a, b, stat=k)


def _compare_poles(cx: _Ctx, where: str, numL, denL, cert_poles) -> None:
    from scipy.optimize import linear_sum_assignment
    n = max(len(numL), len(denL))
    a = np.zeros(n)
    a[n - len(denL):] += denL
    a[n - len(numL):] += numL
    mine = np.roots(_trim(a))
    theirs = np.array([complex(number(p[0]), number(p[1])) for p in cert_poles])
    if len(mine) != len(theirs):
        cx.fail(where, "number of closed_loop_poles", len(mine), len(theirs))
        return
    Dm = np.abs(mine[:, None] - theirs[None, :])
    i, j = linear_sum_assignment(Dm)
    d = float(np.max(Dm[i, j])) if len(i) else 0.0
    _record("closed_loop_poles (roots of denL+numL)", 0.0, d, cx.name, where)
    # roots of a polynomial with clustered roots are determined to ~eps^(1/k) for a cluster of k:
    # 1e-8 for a double root; 1e-6 leaves margin
    if d > 1e-6:
        cx.fail(where, "closed_loop_poles (max distance after matching)", d, 0.0, "tol 1e-6")


def _abs_range(Lat, f_lo: float, f_hi: float, n: int = 4001, numL=None, denL=None, Ts: float = 0.0) -> tuple:
    """min and max of |L| on [f_lo, f_hi]: a uniform grid, its extreme points refined (bounded, scipy)."""
    from scipy.optimize import minimize_scalar
    ff = np.linspace(f_lo, f_hi, n)
    if numL is not None:
        a = np.abs(polyresp(numL, denL, np.exp(2j * math.pi * ff * Ts)))
    else:
        a = np.array([abs(Lat(x)) for x in ff])
    out = []
    for sgn in (1.0, -1.0):
        i = int(np.argmin(sgn * a))
        best = float(a[i])
        lo_, hi_ = ff[max(i - 1, 0)], ff[min(i + 1, n - 1)]
        if hi_ > lo_:
            o = minimize_scalar(lambda x, sg=sgn: sg * abs(Lat(x)), bounds=(lo_, hi_), method="bounded",
                                options={"xatol": 1e-12})
            best = min(best, sgn * float(o.fun)) if sgn > 0 else max(best, -float(o.fun))
        out.append(best)
    return out[0], out[1]


PC_PM_CONVENTION_TOL_DEG = 5.0  # python-control's PM vs ours at its crossover: a convention check (see below)


def _margins_cross_check(cx: _Ctx, where: str, numL, denL, Ts: float, mg: dict) -> None:
    """Cross-check the crossovers with ``control.stability_margins(L, returnall=True)``.

    python-control finds crossovers as roots of polynomials on the unit circle; near z = 1
    (integrators, poles at 0.99) those roots are ill-conditioned, so on these loops its frequencies
    are off by up to ~1 % and it also returns spurious roots where |L| is far from 1 (e.g. 0.45).
    Matching therefore goes through |L| evaluated by us: a python-control gain crossover is *valid*
    if ||L(f)| - 1| <= 2e-2 at its frequency f (spurious ones are counted in the stats, not held
    against the certificate).  Every valid one must lie within 2e-2 relative of one of our
    crossovers (else we missed a crossover: failure); at its frequency its PM must equal our
    ``remainder(angle L, 360) - 180`` to :data:`PC_PM_CONVENTION_TOL_DEG` (a different convention differs by
    180 deg, or by 2 PM when it flips the sign: tens of degrees; the tolerance allows for python-control
    evaluating L at its off-circle root, 2.0 deg on a time-constant member of ipmc2-position-robust whose
    pole pair sits at the Nyquist frequency; the largest difference is in the stats, ``max_pm_deg``). Its discrete
    'poly' method keeps a root z of |L|^2 = 1 while ||z| - 1| < eps**(1/degree) (0.17 on a degree-19 loop) and
    takes the PM of L(z) there: on an MPC's feedback path that nearly cancels the plant's poles the 2.27 Hz
    crossover of finger 3's -20 % gain corner comes out at |z| = 0.895, PM -1.7 deg against 71.9 deg on the
    circle. So a PM off by more than the tolerance is read again by its 'frd' method (L on the unit circle); one
    that agrees there is counted ``off_circle`` and noted, any other is a failure.
    Ours that python-control misses are noted only: each of ours is a bracketed root of log|L|.
    A valid one without a crossover of ours nearby is a near-tangency, not a miss, when |L| stays on
    one side of 1 over the whole 2e-2 neighbourhood (min and max of |L| there, refined; counted as
    ``near_tangent`` in the stats): python-control's roots of |L|^2 = 1 then lie off the circle.
    Phase crossovers likewise (valid if |angle L| within 1 deg of 180; gain margin as a factor,
    20 log10 of it is our dB); z = -1 (Nyquist) and f = 0 are not reported by python-control.
    """
    import warnings
    import control
    L = control.tf(numL, denL, Ts)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gm, pmv, sm, wpc, wgc, wms = control.stability_margins(L, returnall=True)
    except Exception as exc:  # pragma: no cover - python-control failure is reported, not hidden
        cx.report.notes.append(f"{where}: control.stability_margins failed: {exc}")
        return
    st = cx.report.stats.setdefault("python_control", {"valid": 0, "spurious": 0, "missed_by_pc": 0,
                                                       "max_rel_hz": 0.0, "max_pm_deg": 0.0})
    nyq = 0.5 / Ts

    def Lat(f_):
        return complex(polyresp(numL, denL, np.exp(2j * math.pi * np.array([f_]) * Ts))[0])
    mine = [x["hz"] for x in mg["crossovers"]]
    matched = set()
    frd = None
    for w, p_ in zip(np.atleast_1d(wgc), np.atleast_1d(pmv)):
        f_ = float(w) / (2 * math.pi)
        if not (1e-6 < f_ < nyq * (1 - 1e-9)):
            continue
        Lc = Lat(f_)
        if abs(abs(Lc) - 1.0) > 2e-2:
            st["spurious"] += 1
            continue
        st["valid"] += 1
        near = [h for h in mine if abs(h - f_) <= 2e-2 * f_]
        if not near:
            # python-control's unit-circle roots of |L|^2 = 1 include complex pairs close to the circle
            # where |L| comes near 1 without reaching it (designs that push |L| up to just below 1 above
            # their crossover): a crossover exists within 2e-2 of f_ only if log|L| changes sign there
            lo_, hi_ = _abs_range(Lat, f_ * (1 - 2e-2), min(f_ * (1 + 2e-2), nyq), numL=numL, denL=denL, Ts=Ts)
            if hi_ < 1.0 or lo_ > 1.0:
                st["near_tangent"] = st.get("near_tangent", 0) + 1
                gap = (1.0 - hi_) if hi_ < 1.0 else (lo_ - 1.0)
                st["near_tangent_min_gap"] = min(st.get("near_tangent_min_gap", math.inf), gap)
                continue
            cx.fail(where, "python-control gain crossover (|L| = 1 there) missing from the checker's (Hz)", mine, f_,
                    f"|L| ranges over [{lo_:.6g}, {hi_:.6g}] within 2 % of it")
            continue
        h = min(near, key=lambda h: abs(h - f_))
        matched.add(h)
        st["max_rel_hz"] = max(st["max_rel_hz"], abs(h - f_) / h)
        dpm = abs(_pm_deg(Lc) - float(p_))
        if dpm <= PC_PM_CONVENTION_TOL_DEG:
            st["max_pm_deg"] = max(st["max_pm_deg"], dpm)
        if dpm > PC_PM_CONVENTION_TOL_DEG:
            # the discrete 'poly' method evaluates L at its root z of |L|^2 = 1, kept when ||z| - 1| is below
            # eps**(1/deg) (~0.17 here), not at exp(j w Ts): on ill-conditioned loops its PM is of an off-circle
            # point.  Its 'frd' method evaluates L on the unit circle: the convention is checked against that.
            if frd is None:
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        _, fpm, _, _, fwgc, _ = control.stability_margins(L, returnall=True, method="frd")
                    frd = list(zip(np.atleast_1d(fwgc) / (2 * math.pi), np.atleast_1d(fpm)))
                except Exception as exc:  # pragma: no cover - reported, and the poly PM is then held as it is
                    cx.report.notes.append(f"{where}: control.stability_margins(method='frd') failed: {exc}")
                    frd = []
            alt = sorted(((abs(h_ - f_), q) for h_, q in frd if abs(h_ - f_) <= 2e-2 * f_), key=lambda t: t[0])
            alt = [q for _, q in alt]  # the nearest of its crossovers first
            if alt and abs(_pm_deg(Lc) - float(alt[0])) <= PC_PM_CONVENTION_TOL_DEG:
                st["off_circle"] = st.get("off_circle", 0) + 1
                cx.report.notes.append(f"{where}: python-control's poly PM {float(p_):.6g} deg at {f_:.6g} Hz is of an "
                                       f"off-circle root; its frd method gives {float(alt[0]):.6g} deg there")
                continue
            st["max_pm_deg"] = max(st["max_pm_deg"], dpm)
            cx.fail(where, f"python-control PM at {f_:.6g} Hz vs remainder(angle L, 360) - 180 there", _pm_deg(Lc),
                    float(p_), f"convention check, tol {PC_PM_CONVENTION_TOL_DEG:g} deg", label="python-control")
    for h in mine:
        if 1e-6 < h < nyq * (1 - 1e-9) and h not in matched:
            st["missed_by_pc"] += 1
    minep = [x["hz"] for x in mg["phase_crossovers"]]
    for w, g_ in zip(np.atleast_1d(wpc), np.atleast_1d(gm)):
        f_ = float(w) / (2 * math.pi)
        if not (1e-6 < f_ < nyq * (1 - 1e-9)):
            continue
        Lp = Lat(f_)
        if abs(abs(math.degrees(np.angle(Lp))) - 180.0) > 1.0:
            st["spurious"] += 1
            continue
        if not any(abs(h - f_) <= 2e-2 * f_ for h in minep):
            cx.fail(where, "python-control phase crossover missing from the checker's (Hz)", minep, f_)
            continue
        h = min(minep, key=lambda h: abs(h - f_))
        mine_db = next(x["gain_margin_db"] for x in mg["phase_crossovers"] if x["hz"] == h)
        _record("python-control GM dB at matched phase crossover", mine_db, 20 * math.log10(float(g_)), cx.name, where)


# ---------------------------------------------------------------------------------- uncertainty
_MEMBER_NAME = re.compile(r"^(?P<plant>.+?)~(?P<kind>[a-z_]+)\[(?:(?P<corner>lo|hi)|(?P<d>d?)(?P<i>\d+))\]"
                          r"(?:x(?P<f>\d+\.\d+))?$")
# a design corner's pole radii are clipped to stay below this (README: design_corners)
CORNER_RADIUS_MAX = 0.9999


def design_corner(base: PlantModel, kind: str, factor: float) -> tuple:
    """A design corner of a gain or pole-radius set (README: ``design_corners: true``).

    gain: ``num = factor * base num``, ``den = base den``; pole_radius: every pole p of the base moved
    to radius ``min(|p| factor, CORNER_RADIUS_MAX)`` at its angle (poles at 0 stay), ``den`` the monic
    polynomial of those poles, ``num = base num * den(1) / base den(1)`` (the base's DC gain kept).

    Parameters
    ----------
    base : PlantModel
    kind : str
        ``gain`` or ``pole_radius``.
    factor : float
        ``1 - amount`` (``lo``) or ``1 + amount`` (``hi``).

    Returns
    -------
    num, den : ndarray
        Normalised (monic den).
    """
    bn, bd = np.asarray(base.num, float), np.asarray(base.den, float)
    if kind == "gain":
        return normalise_tf(bn * factor, bd)
    if kind != "pole_radius":
        raise ValueError(f"design corners are defined for gain and pole_radius sets, not {kind!r}")
    poles = np.roots(bd) if len(bd) > 1 else np.zeros(0, complex)
    moved = []
    for p in poles:
        r = abs(p)
        moved.append(p if r == 0 else p / r * min(r * factor, CORNER_RADIUS_MAX))
    den = np.real(_poly_from_roots(moved)) if moved else np.ones(1)
    num = bn * (float(np.sum(den)) / float(np.sum(bd)))
    return normalise_tf(num, den)


def _member_problem(u: dict, base: PlantModel | None, name: str, num, den, design: bool, index: int,
                    corner: str | None = None) -> str | None:
    """Why a sampled member (verification or design) is not a member of its set, or None.

    Names: ``<plant>~<perturb>[<i>]`` (verification member i) or ``[d<i>]`` (design member i, a random
    stream of its own), with ``x<factor>`` (4 decimals) for gain and pole-radius sets.  Structure:
    gain: the base's num times one factor in 1 +/- amount, the base's den; pole_radius: den_i =
    base den_i f^i (every pole scaled by f in 1 +/- amount), num a multiple of the base's keeping its
    DC gain; rounding (base in ``tf`` form): every coefficient within half a unit of the last of
    ``digits`` significant digits of the base's; (base in ``zpk`` form, or the set's ``form: zpk``) the
    member redrawn from the plant file's printed poles, zeros and gain (:mod:`uncertainty_sets`).  Interval members are not checked here.
    ``corner`` (``"lo"``/``"hi"``): a design corner ``<plant>~<perturb>[lo|hi]x<factor>``, factor
    exactly 1 -/+ amount, num/den as :func:`design_corner` builds them (to PLANT_RTOL).
    """
    m = _MEMBER_NAME.match(str(name or ""))
    kind = u.get("perturb")
    if not m:
        return f"name {name!r} is not <plant>~<perturb>[{'d' if design else ''}<i>]..."
    if m.group("kind") != kind or (u.get("plant") and m.group("plant") != u.get("plant")):
        return f"name {name!r} does not name the set's plant {u.get('plant')!r} and perturbation {kind!r}"
    if corner is not None:
        if m.group("corner") != corner:
            return f"name {name!r}: expected the design corner [{corner}]"
    elif m.group("corner") is not None:
        return f"name {name!r} names a design corner where a sampled member is expected"
    elif bool(m.group("d")) != design or int(m.group("i")) != index:
        return f"name {name!r}: expected index {'d' if design else ''}{index}"
    if base is None:
        return None
    num, den = normalise_tf(num, den)
    bn, bd = np.asarray(base.num, float), np.asarray(base.den, float)
    fac = float(m.group("f")) if m.group("f") else None
    if kind in ("gain", "pole_radius", "time_constant"):
        amt = quantity(u["amount"], "%") / 100.0 if u.get("amount") is not None else number(u.get("amount_pct")) / 100
    if kind == "time_constant":
        return _time_constant_problem(base, num, den, fac, amt, corner, name)
    if corner is not None:
        if kind not in ("gain", "pole_radius"):
            return f"design corners are defined for gain, pole_radius and time_constant sets, not {kind!r}"
        f_c = 1.0 - amt if corner == "lo" else 1.0 + amt
        if fac is None or f"{f_c:.4f}" != m.group("f"):
            sign = "-" if corner == "lo" else "+"
            return f"name {name!r}: the {corner} corner's factor is {f_c:.4f} (1 {sign} amount)"
        en, ed = design_corner(base, kind, f_c)
        for what, a, b in (("num", num, en), ("den", den, ed)):
            if len(a) != len(b):
                return f"{what} has {len(a)} coefficients, the {corner} corner's {len(b)}"
            scale = max(float(np.max(np.abs(b))), 1e-300)
            d = float(np.max(np.abs(a - b))) / scale
            _record(f"design corner {what} (max|diff|/max|coef|)", 0.0, d, "", name)
            if d > PLANT_RTOL:
                return (f"{what} {a.tolist()} is not the {corner} corner's {b.tolist()} (factor {f_c!r}; max |diff| / "
                        f"max |coef| = {d:.3g} > {PLANT_RTOL:g})")
        return None
    if kind in ("gain", "pole_radius"):
        if len(num) != len(bn) or len(den) != len(bd):
            return "coefficient count differs from the base plant's"
        nz = np.abs(bn) > 0
        ratio = num[nz] / bn[nz]
        if np.ptp(ratio) > 1e-9 * abs(ratio[0]) or np.any(np.abs(num[~nz]) > 0):
            return f"num is not a multiple of the base's (ratios {ratio.tolist()})"
        if kind == "gain":
            if float(np.max(np.abs(den - bd))) > 1e-12:
                return "a gain member's den differs from the base's"
            f = float(ratio[0])
        else:
            i = np.arange(len(bd))
            nzd = (np.abs(bd) > 0) & (i > 0)
            if not nzd.any():
                return "the base has no pole to scale"
            j = int(np.argmax(nzd))
            f = float((den[j] / bd[j]) ** (1.0 / j))
            if float(np.max(np.abs(den - bd * f ** i))) > 1e-9 * float(np.max(np.abs(bd))):
                return f"den is not the base's with every pole scaled by one factor ({f!r})"
            if not math.isclose(dc_gain(num, den), base.dc_gain, rel_tol=1e-9):
                return f"DC gain {dc_gain(num, den)!r} differs from the base's {base.dc_gain!r}"
        if abs(f - 1.0) > amt * (1 + 1e-12):
            return f"factor {f!r} outside 1 +/- {amt:g}"
        if fac is None or abs(f - fac) > 0.5e-4 * (1 + 1e-9) + 1e-15:
            return f"factor {f!r} does not round to the name's x{m.group('f')}"
    elif kind == "rounding" and (u.get("form") or base.form) == "tf" and u.get("digits") is not None:
        dig = int(u["digits"])
        if len(num) != len(bn) or len(den) != len(bd):
            return "coefficient count differs from the base plant's"
        for what, a, b in (("num", num, bn), ("den", den, bd)):
            for k, (x, x0) in enumerate(zip(a, b)):
                half = 0.5 * 10.0 ** (math.floor(math.log10(abs(x0))) - dig + 1) if x0 != 0 else 0.0
                if abs(x - x0) > half * (1 + 1e-9) + 1e-15:
                    return (f"{what}[{k}] = {x!r} is not within half a unit of the {dig}th significant digit of "
                            f"the base's {x0!r}")
    elif kind == "rounding" and (u.get("form") or base.form) == "zpk" and u.get("digits") is not None and base.file:
        zpk_rounding_problem = uncertainty_sets.zpk_rounding_problem  # the printed poles, zeros and gain, redrawn
        return zpk_rounding_problem(load_yaml(base.file), int(u["digits"]), int(u.get("seed", 0)), index, design,
                                    num, den, table=u.get("form") == "zpk")
    return None


def _time_constant_problem(base: PlantModel, num, den, fac, amt: float, corner, name) -> str | None:
    """A member of a time-constant set (README: every pole's continuous-time time constant times one factor f).

    Each base pole p = exp(s Ts) that has a continuous-time counterpart (not at z = 1, not at 0, not on the
    negative real axis) must be at exp(s Ts / f) in the member, the others where they are, with one f for
    all, within 1 +/- amount (exactly 1 -/+ amount for a design corner), rounding to the name's factor;
    the DC gain is the base's. The factor is recovered here from the slowest moved pole.
    """
    bp = np.roots(np.asarray(base.den, float))
    mp = np.roots(np.asarray(den, float))
    if len(bp) != len(mp):
        return "pole count differs from the base plant's"
    moves = [(abs(p - 1) > 1e-6) and abs(p) > 1e-12 and not (abs(p.imag) <= 1e-12 and p.real < 0) for p in bp]
    movable = [p for p, mv in zip(bp, moves) if mv]
    if not movable:
        return "the base has no pole with a time constant to scale"
    # scaling every s by 1/f keeps their order: the slowest moved pole stays the slowest (same half-plane sign)
    kept = [p for p, mv in zip(bp, moves) if not mv]
    ref = max(movable, key=lambda p: (abs(p), p.imag >= 0))
    others = [q for q in mp if all(abs(q - k) > 1e-9 * max(1.0, abs(k)) for k in kept)]
    if not others:
        return "no member pole moved"
    cand = max(others, key=lambda q: (abs(q), (q.imag >= 0) == (ref.imag >= 0)))
    f = float(np.real(np.log(ref) / np.log(cand)))
    if corner is not None:
        want = 1.0 - amt if corner == "lo" else 1.0 + amt
        if abs(f - want) > 1e-6:
            return f"name {name!r}: the {corner} corner's factor is {want:.4f}, the poles say {f!r}"
    elif abs(f - 1.0) > amt * (1 + 1e-9):
        return f"factor {f!r} outside 1 +/- {amt:g}"
    if fac is None or abs(f - fac) > 0.5e-4 * (1 + 1e-6) + 1e-9:
        return f"factor {f!r} does not round to the name's x{fac}"
    left = list(mp)
    for p, mv in zip(bp, moves):
        want = np.exp(np.log(p) / f) if mv else p
        j = int(np.argmin([abs(q - want) for q in left]))
        if abs(left[j] - want) > 1e-6 * max(1.0, abs(want)):
            return f"pole {p!r} should move to {want!r} (factor {f!r}); nearest member pole {left[j]!r}"
        left.pop(j)
    if not math.isclose(dc_gain(num, den), base.dc_gain, rel_tol=1e-9):
        return f"DC gain {dc_gain(num, den)!r} differs from the base's {base.dc_gain!r}"
    return None


def _check_design_samples(cx: _Ctx, rows: list, unc: list, spec: SpecData, models: list | None = None) -> None:
    """Design samples: the plant rows with ``role: design_sample`` (their own num/den).

    Per set: its design corners first when the spec's set says ``design_corners: true`` (gain and
    pole-radius sets: ``<plant>~<perturb>[lo]x<1 - amount>`` and ``[hi]x<1 + amount>``, rebuilt by
    :func:`design_corner` from the base plant), then ``design_samples`` members drawn from a random
    stream of their own (names ``<plant>~<perturb>[d<i>]...``), each checked to be a member of its set
    (:func:`_member_problem`) and different from every verification member (independent streams).
    """
    ds = [r for r in rows if r.get("role") == "design_sample"]
    by_label = {uncertainty_label(su): su for su in spec.uncertainty}

    def corners_of(u):
        su = by_label.get(u.get("name")) or {}
        return bool(su.get("design_corners", False))
    def joined_of(u):  # design-pool members that joined synthesis, in the order they did
        return list((u.get("design_pool") or {}).get("joined_synthesis") or [])
    want = sum(int(u.get("design_samples") or 0) + len(joined_of(u)) + (2 if corners_of(u) else 0) for u in unc)
    for su in spec.uncertainty:
        if su.get("design_corners") and su.get("perturb") not in ("gain", "pole_radius", "time_constant"):
            cx.problem("spec", f"uncertainty set {uncertainty_label(su)}: design_corners is defined for gain and "
                               f"pole_radius sets only, not {su.get('perturb')!r}")
    if not ds and not want:
        return
    if len(ds) != want:
        cx.fail("plants", "design samples (count = sum of the sets' design_samples, + 2 per set with design_corners)",
                want, len(ds))
    by_name = {m.name: m for m in (models or [])}
    used = set()
    for u in unc:
        k = int(u.get("design_samples") or 0)
        base = by_name.get(u.get("plant"))
        su = by_label.get(u.get("name")) or {}
        if corners_of(u):
            for corner in ("lo", "hi"):
                pref = f"{u.get('plant')}~{u.get('perturb')}[{corner}]"
                rc = [r for r in ds if str(r.get("name", "")).startswith(pref)]
                if len(rc) != 1:
                    cx.fail("plants", f"design corner [{corner}] of set {u.get('name')} (rows)", 1, len(rc))
                    continue
                r = rc[0]
                used.add(r.get("name"))
                why = _member_problem(dict(su, plant=u.get("plant")), base, r.get("name"), r["num"], r["den"], True, 0,
                                      corner=corner)
                if why:
                    cx.problem(f"plant {r.get('name')}", f"design corner of {u.get('name')}: {why}")
        pref = f"{u.get('plant')}~{u.get('perturb')}[d"
        mine = [r for r in ds if str(r.get("name", "")).startswith(pref)]
        joined = joined_of(u)
        pool = int(su.get("design_pool", 0) or 0)
        if u.get("design_pool") is not None or pool:
            cx.equal(f"uncertainty {u.get('name')}", "design_pool size (spec vs certificate)", pool,
                     (u.get("design_pool") or {}).get("size"))
        if len(mine) != k + len(joined):
            cx.fail("plants", f"design samples of set {u.get('name')} (+ pool members joined)", k + len(joined),
                    len(mine))
        ver_nums = {tuple(normalise_tf(m["num"], m["den"])[0].tolist()) for m in u.get("members") or []}
        for i, r in enumerate(mine):
            used.add(r.get("name"))
            index = i
            if i >= k:  # a pool member: the design stream's draw k .. k + pool - 1, named where it joined
                mi = re.search(r"\[d(\d+)\]", str(r.get("name", "")))
                index = int(mi.group(1)) if mi else -1
                if i - k >= len(joined) or r.get("name") != joined[i - k]:
                    cx.problem(f"plant {r.get('name')}", "design sample beyond the set's design_samples that is not "
                                                         "the next pool member its design_pool lists as joined")
                if not k <= index < k + pool:
                    cx.problem(f"plant {r.get('name')}", f"pool member index {index} outside the pool's draws "
                                                         f"{k}..{k + pool - 1}")
            why = _member_problem(u, base, r.get("name"), r["num"], r["den"], True, index)
            if why:
                cx.problem(f"plant {r.get('name')}", f"design sample of {u.get('name')}: {why}")
            if tuple(normalise_tf(r["num"], r["den"])[0].tolist()) in ver_nums:
                cx.problem(f"plant {r.get('name')}", "design sample equals a verification member: the design "
                                                     "stream is not independent of the verification members")
    for r in ds:
        if r.get("name") not in used:
            cx.problem(f"plant {r.get('name')}", "design sample belongs to no uncertainty set of the certificate")


def _check_uncertainty(cx: _Ctx, unc: list, spec: SpecData, nominal: PlantModel, ctrl: Controller, c: dict,
                       models: list) -> bool:
    from scipy.stats import beta
    by_label = {uncertainty_label(u): u for u in spec.uncertainty}
    names = [u.get("name") for u in unc]
    cx.equal("uncertainty", "sets (spec vs certificate)", sorted(by_label), sorted(n for n in names if n))
    all_ok = True
    for u in unc:
        where = f"uncertainty {u.get('name')}"
        su = by_label.get(u.get("name"))
        if su is None:
            continue
        mem = u.get("members") or []
        n = len(mem)
        k = sum(1 for m in mem if m.get("passed"))
        cx.equal(where, "samples", int(su.get("samples", 200)), u.get("samples"))
        cx.equal(where, "len(members)", n, u.get("samples"))
        cx.equal(where, "seed", int(su.get("seed", 0)), u.get("seed"))
        cx.equal(where, "design_samples", int(su.get("design_samples", 0)), u.get("design_samples"))
        cx.equal(where, "perturb", su.get("perturb"), u.get("perturb"))
        cx.equal(where, "passed_members", k, u.get("passed_members"))
        if n:
            cx.close(where, "fraction", k / n, u.get("fraction"), rtol=1e-12, atol=0)
        conf = float(su.get("confidence", 0.95))
        cx.close(where, "confidence", conf, u.get("confidence"), rtol=0, atol=0)
        lb = 0.0 if k == 0 else float(beta.ppf(1 - conf, k, n - k + 1))
        cx.close(where, "fraction_lower_bound (Clopper-Pearson)", lb, u.get("fraction_lower_bound"), rtol=1e-9,
                 atol=1e-12)
        ok = True
        if su.get("min_pass_fraction") is not None:
            need = quantity(su["min_pass_fraction"], "%") / 100.0
            rq = u.get("requirement") or {}
            if not rq:
                cx.problem(where, "min_pass_fraction in the spec but no requirement in the certificate")
            else:
                cx.close(where, "pass fraction requirement limit", need, rq.get("limit"), rtol=1e-12, atol=0)
                cx.close(where, "pass fraction requirement value", lb, rq.get("value"), rtol=1e-9, atol=1e-12)
                cx.equal(where, "pass fraction requirement passed", lb >= need, rq.get("passed"))
            ok = lb >= need
        elif u.get("requirement"):
            cx.problem(where, "requirement present without min_pass_fraction in the spec")
        cx.equal(where, "passed", ok, u.get("passed"))
        all_ok = all_ok and ok
        gains = []
        for m in mem:
            g = dc_gain(*normalise_tf(m["num"], m["den"]))
            gains.append(g)
            if "dc_gain" in m:
                cx.close(f"{where} {m.get('member')}", "dc_gain", g, m["dc_gain"], rtol=1e-9, atol=1e-15,
                         stat="member dc_gain")
        fin = [g for g in gains if math.isfinite(g)]
        if fin and u.get("dc_gain_range"):
            cx.close(where, "dc_gain_range[0]", min(fin), u["dc_gain_range"][0], rtol=1e-9, atol=1e-15)
            cx.close(where, "dc_gain_range[1]", max(fin), u["dc_gain_range"][1], rtol=1e-9, atol=1e-15)
        base = next((pm for pm in models if pm.name == (u.get("plant") or nominal.name)), None)
        if su.get("of") and base is not None and base.name != su.get("of"):
            base = None
        for i, m in enumerate(mem):
            why = _member_problem(dict(su, plant=u.get("plant") or nominal.name), base, m.get("member"), m["num"],
                                  m["den"], False, i)
            if why:
                cx.problem(f"{where} {m.get('member')}", f"member of {u.get('name')}: {why}")
        if u.get("breakdown") is not None:
            _check_breakdown(cx, where, u["breakdown"], mem, spec)
        if u.get("gain_interval") is not None and su.get("perturb") == "gain":
            check_gain_interval = uncertainty_sets.check_gain_interval  # by bisection on the closed-loop roots
            check_gain_interval(cx, where, u["gain_interval"], c, base, quantity(su["amount"], "%") / 100.0, number)
        if mem:
            worst = min(mem, key=lambda m: (bool(m.get("passed")), number(m.get("worst_relative_slack"))))
            wm = u.get("worst_member") or {}
            cx.equal(where, "worst_member", worst.get("member"), wm.get("member"))
            same = next((m for m in mem if m.get("member") == wm.get("member")), None)
            if same is not None:
                for k_ in sorted(set(same) & set(wm)):
                    if json.dumps(same[k_], sort_keys=True) != json.dumps(wm[k_], sort_keys=True):
                        cx.fail(where, f"worst_member.{k_} vs its entry in members", same[k_], wm[k_])
            _check_member_loops(cx, where, mem, spec, nominal, ctrl, c)
            if wm and c.get("type") != "mpc":
                with_voltage = any(r.get("name") == "voltage" for s_ in (cx.cert.get("verification") or {})
                                   .get("scenarios", []) for r in s_.get("requirements") or [])
                _reverify_member(cx, where, wm, spec, nominal, ctrl, c, with_voltage)
    return all_ok


def _check_breakdown(cx: _Ctx, where: str, b: dict, mem: list, spec: SpecData) -> None:
    """The failure breakdown of a set, re-derived from the members.

    A member is unreachable when one of the spec's reference levels lies outside [K u_min, K u_max] for its
    DC gain K (computed here from its num/den); the others' failures are counted per requirement from
    their ``failed`` entries (each member once per requirement), with the worst value (largest for a
    maximum, smallest for a minimum) and its member. The first listed ``failures`` strings of each member
    must name its first ``failed`` entries.
    """
    levels = [value for sc in spec.scenarios for _, value, _ in sc.events]
    unreachable = []
    for m in mem:
        K = dc_gain(*normalise_tf(m["num"], m["den"]))
        if math.isfinite(K):
            lo, hi = sorted((K * spec.u_min, K * spec.u_max))
            if any(not (lo - 1e-12 <= v <= hi + 1e-12) for v in levels):
                unreachable.append(m.get("member"))
        for i, (txt, f) in enumerate(zip(m.get("failures") or [], m.get("failed") or [])):
            if not txt.startswith(str(f.get("where"))) or f": {f.get('requirement')} " not in txt:
                cx.fail(f"{where} {m.get('member')}", f"failed[{i}] vs failures[{i}]", txt,
                        f"{f.get('where')}: {f.get('requirement')}")
    ub = b.get("unreachable") or {}
    cx.equal(where, "breakdown.unreachable.names", sorted(unreachable), sorted(ub.get("names") or []))
    cx.equal(where, "breakdown.unreachable.members", len(unreachable), ub.get("members"))
    cx.equal(where, "breakdown.failing_members", sum(1 for m in mem if not m.get("passed")), b.get("failing_members"))
    rows = {}
    for m in mem:
        if m.get("passed") or m.get("member") in unreachable:
            continue
        seen = set()
        for f in m.get("failed") or []:
            r = rows.setdefault(f["requirement"], {"members": 0, "worst": None, "who": None, "kind": f["kind"]})
            if f["requirement"] not in seen:
                seen.add(f["requirement"])
                r["members"] += 1
            v = number(f["value"])
            if r["worst"] is None or (v > r["worst"] if f["kind"] == "max" else v < r["worst"]):
                r["worst"], r["who"] = v, m.get("member")
    got = {r.get("requirement"): r for r in b.get("by_requirement") or []}
    cx.equal(where, "breakdown requirements", sorted(rows), sorted(got))
    for name, r in rows.items():
        g = got.get(name) or {}
        cx.equal(where, f"breakdown {name} members", r["members"], g.get("members"))
        cx.close(where, f"breakdown {name} worst_value", r["worst"], number(g.get("worst_value")), rtol=0, atol=0)


MEMBER_FAILURES_LISTED = 5
MEMBER_MESSAGES_LISTED = 10      # member summaries that disagree: listed per set, the rest counted
_FAILURE_ENTRY = re.compile(r"^(.*?)(?: step (\d+))?: (\w+) (\S+) \(limit (\S+)\)$")


def _relative_slack(v: float, lim: float, kind: str, ok: bool) -> float:
    """(limit - value) / |limit| for a maximum, (value - limit) / |limit| for a minimum; non-finite: -inf."""
    slack = (lim - v) if kind == "max" else (v - lim)
    if not math.isfinite(slack):
        return -math.inf
    return slack / abs(lim) if lim else (0.0 if ok else -math.inf)


def _printed_matches(text: str, value: float) -> bool:
    """A failure entry's value (printed with 4 significant digits, or inf/-inf/nan) vs the checker's."""
    try:
        x = number(text)
    except ValueError:
        return False
    if not (math.isfinite(x) and math.isfinite(value)):
        return (math.isnan(x) and math.isnan(value)) or x == value
    return abs(x - value) <= 5e-4 * abs(value) * (1 + 1e-9) + 1e-12


def _parse_failures(cx: _Ctx, wmn: str, entries) -> list:
    """``"<scenario>[ step i]: <requirement> <value> (limit <limit>)"`` -> (scenario, step, name, value text)."""
    out = []
    for s_ in entries or []:
        m = _FAILURE_ENTRY.match(s_)
        if not m:
            cx.problem(wmn, f"cannot read failure entry {s_!r}")
            continue
        out.append((m.group(1), int(m.group(2)) if m.group(2) is not None else None, m.group(3), m.group(4)))
    return out


def _check_member_loops(cx: _Ctx, where: str, mem: list, spec: SpecData, nominal: PlantModel, ctrl: Controller,
                        c: dict) -> None:
    """Every member's loop requirements (margins, Ms, crossover, stability, zero steady-state error).

    The loop analysis of a member is cheap (no simulation), so every member's summary is checked
    against it: a member failing a loop requirement is not ``passed``; its ``worst_relative_slack``
    (the minimum over every requirement instance) is at most its smallest loop relative slack, and
    equal to it when its failures are loop failures only (the listed failures complete, i.e. fewer
    than MEMBER_FAILURES_LISTED); every listed ``loop: <requirement> <value>`` is a loop failure the
    checker finds, at the printed value (4 significant digits); a complete list names every one.
    The scenario requirements need simulation: the worst member's are re-derived (:func:`_reverify_member`).
    """
    st = cx.report.stats.setdefault("member_loops", {"members": 0, "loop_failures": 0, "max_slack_diff": 0.0})
    n_bad = [0]

    def mfail(*args, **kw):
        n_bad[0] += 1
        if n_bad[0] <= MEMBER_MESSAGES_LISTED:
            cx.fail(*args, **kw)
    for m in mem:
        name = m.get("member")
        wmn = f"{where} {name}"
        num, den = normalise_tf(m["num"], m["den"])
        pm = PlantModel(name or "member", tuple(num.tolist()), tuple(den.tolist()), nominal.Ts, nominal.output_unit,
                        nominal.band_hz, "recorded")
        lreqs, _, _, _ = loop_requirements(pm, ctrl, c, spec, need_margins=False)
        st["members"] += 1
        loop_fail = {rn: v for rn, (v, lim, kind, ok) in lreqs.items() if not ok}
        st["loop_failures"] += len(loop_fail)
        loop_min = min(_relative_slack(v, lim, kind, ok) for v, lim, kind, ok in lreqs.values())
        if loop_fail and m.get("passed"):
            mfail(wmn, "member passed (it fails loop requirements)", False, True, f"{sorted(loop_fail)}")
        listed = _parse_failures(cx, wmn, m.get("failures"))
        complete = len(listed) < MEMBER_FAILURES_LISTED
        for sc_, step, rn, vt in listed:
            if sc_ != "loop":
                continue
            if rn not in loop_fail:
                mfail(wmn, f"listed loop failure {rn!r} (the checker finds it met)",
                        lreqs.get(rn, (None,))[0], vt)
            elif not _printed_matches(vt, loop_fail[rn]):
                mfail(wmn, f"listed loop failure {rn} value (4 digits)", loop_fail[rn], vt)
        if complete:
            missing = sorted(set(loop_fail) - {rn for sc_, _, rn, _ in listed if sc_ == "loop"})
            if missing:
                mfail(wmn, "loop failures missing from the (complete) failures list", missing, m.get("failures"))
        ws = number(m.get("worst_relative_slack"))
        if math.isfinite(loop_min) and not ws <= loop_min + 1e-6 * abs(loop_min) + 1e-9:
            mfail(wmn, "worst_relative_slack (at most the smallest loop relative slack)", loop_min, ws)
        only_loop = complete and loop_fail and listed and all(sc_ == "loop" for sc_, _, _, _ in listed)
        if only_loop and cx.close(wmn, "worst_relative_slack (its failures are loop failures only)", loop_min, ws,
                                  stat="member worst_rel_slack (loop)") and math.isfinite(loop_min + ws):
            st["max_slack_diff"] = max(st["max_slack_diff"], abs(loop_min - ws))
    if n_bad[0] > MEMBER_MESSAGES_LISTED:
        cx.problem(where, f"{n_bad[0] - MEMBER_MESSAGES_LISTED} more member disagreements of this set not listed "
                          f"({n_bad[0]} in all)")


def _reverify_member(cx: _Ctx, where: str, wm: dict, spec: SpecData, nominal: PlantModel, ctrl: Controller,
                     c: dict, with_voltage: bool) -> None:
    """Simulate the recorded worst member from its num/den and re-derive its verdict and worst slack."""
    num, den = normalise_tf(wm["num"], wm["den"])
    pm = PlantModel(wm.get("member", "member"), tuple(num.tolist()), tuple(den.tolist()), nominal.Ts,
                    nominal.output_unit, nominal.band_hz, "recorded")
    rel = []
    fails = []
    fail_vals = {}
    for sc in spec.scenarios + amplitude.rungs(spec, pm, ctrl):  # a member's verdict counts its amplitude checks
        sc = rig.loaded(sc, pm)
        y, u, uc = simulate_loop(pm, ctrl, sc.r, sc.d, sc.noise, spec.u_min, spec.u_max)
        vals = _scenario_values(sc, spec, y, u, uc, pm.Ts)
        items = rig.member_items(sc, pm, ctrl, y)
        for ms in vals["steps"]:
            for rn, vk in STEP_REQ_VALUE.items():
                lim = sc.limits.get(REQ_LIMIT_KEY[rn])
                if lim is not None:
                    items.append((rn, ms[vk], lim, "max", ms["step"]))
        if sc.limits.get("tracking_error_max") is not None:
            items.append(("tracking_error", vals["tracking_error_max"], sc.limits["tracking_error_max"], "max", None))
        if sc.limits.get("commanded_voltage_max") is not None:
            items.append(("commanded_voltage", vals["commanded_voltage"], sc.limits["commanded_voltage_max"], "max",
                          None))
        if sc.limits.get("saturated_time_max") is not None:
            items.append(("saturated_time", vals["saturated_time_s"], sc.limits["saturated_time_max"], "max", None))
        if with_voltage:
            items.append(("voltage", vals["voltage"], max(abs(spec.u_min), abs(spec.u_max)), "max", None))
        for rn, v, lim, kind, st in items:
            ok = _verdict(v, lim, kind)
            if not ok:
                fails.append((sc.name, st, rn))
                fail_vals[(sc.name, st, rn)] = v
            rel.append((rn, v, lim, kind, ok))
    lreqs, _, _, _ = loop_requirements(pm, ctrl, c, spec, need_margins=False)
    fr = [(rn, v, lim, kind, ok) for rn, (v, lim, kind, ok) in lreqs.items()]
    for rn, v, lim, kind, ok in fr:
        if not ok:
            fails.append(("loop", None, rn))
            fail_vals[("loop", None, rn)] = v
        rel.append((rn, v, lim, kind, ok))
    passed = not fails
    cx.equal(f"{where} worst member {wm.get('member')}", "re-verified passed", passed, wm.get("passed"))

    # relative slack of every requirement instance (zero_steady_state_error: its limit is the
    # resolution 1e-6 %, so (1e-6 - value) / 1e-6)
    worst = min(_relative_slack(v, lim, kind, ok) for rn, v, lim, kind, ok in rel)
    w_cert = number(wm.get("worst_relative_slack"))
    # voltage's relative slack is never the minimum (|u| <= limit by construction), so whether a
    # certificate counted it does not matter unless it is
    cx.close(f"{where} worst member {wm.get('member')}", "worst_relative_slack", worst, w_cert, stat="worst_rel_slack")
    # the certificate lists the member's first failures ("<scenario>[ step i]: <requirement> <value>
    # (limit <limit>)", at most MEMBER_FAILURES_LISTED of them, in its own order): each must be one of
    # the checker's, and there must be as many as the checker finds, up to that cap
    wmn = f"{where} worst member {wm.get('member')}"
    parsed = _parse_failures(cx, wmn, wm.get("failures"))
    cert_f = [(a, b, r) for a, b, r, _ in parsed]
    for a, b, r, vt in parsed:
        key = (a, b, r)
        if key in fail_vals and not _printed_matches(vt, fail_vals[key]):
            cx.fail(wmn, f"listed failure {a}{'' if b is None else f' step {b}'}: {r} value (4 digits)",
                    fail_vals[key], vt)
    unknown = [f for f in cert_f if f not in fails]
    if unknown:
        cx.fail(wmn, "failures listed that the checker does not find (scenario, step, requirement)", fails, unknown)
    if len(cert_f) != min(len(fails), MEMBER_FAILURES_LISTED):
        cx.fail(wmn, f"number of failures listed (the first, at most {MEMBER_FAILURES_LISTED})",
                min(len(fails), MEMBER_FAILURES_LISTED), len(cert_f), f"checker's failures: {fails}")


# ---------------------------------------------------------------------------------- MPC
def _mpc_setup(cx: _Ctx, c: dict, spec: SpecData, nominal: PlantModel, ctrl: Controller, Ts: float,
               scenarios: list = ()):
    law_d = c.get("law")
    if law_d is None:
        cx.problem("controller", "MPC certificate lacks law (controller['law']): its QP law cannot be rebuilt, "
                                 "so no scenario with an active bound can be re-checked")
        return None
    try:
        law = MPCLaw(law_d, Ts)
    except (KeyError, ValueError, TypeError, np.linalg.LinAlgError) as exc:
        cx.problem("controller", f"MPC law cannot be read: {exc}")
        return None
    n = law.n
    where = "mpc law"
    if law_d.get("disturbance_model", "output") != "output":
        # the checker's law (observer on [x; d], targets from r - d) is the output-disturbance law only
        cx.problem(where, f"disturbance_model {law_d.get('disturbance_model')!r}: this checker re-derives only the "
                          "output-disturbance law, so the certificate cannot be checked independently")
        return None
    missing = [k for k in ("A", "B", "C", "Q", "P", "rho", "sigma", "horizon", "u_min", "u_max", "slew_max_V_per_s",
                           "observer", "solver") if k not in law_d]
    missing += [f"observer.{k}" for k in ("A", "B", "C", "M", "form") if k not in (law_d.get("observer") or {})]
    if missing:
        cx.problem(where, f"law lacks {missing} (the contract of controller.law)")
    sol = law.solver
    if sol.get("name") != "osqp":
        cx.problem(where, f"law.solver.name is {sol.get('name')!r}, the contract says osqp")
    # the contract: the law is OSQP's embedded code (codegen, embedded mode 1), which has neither polishing
    # nor adaptive rho; the tolerances below are derived from the termination criteria alone
    form = (law_d.get("embedded") or {}).get("form") if isinstance(law_d.get("embedded"), dict) else None
    if form != "osqp-embedded-1":
        cx.problem(where, f"law.embedded.form is {form!r}: the contract is OSQP's embedded law 'osqp-embedded-1'")
    if sol.get("polishing") is not False:
        cx.problem(where, f"law.solver.polishing is {sol.get('polishing')!r}: OSQP's embedded law has no polishing")
    if sol.get("adaptive_rho") is not False:
        cx.problem(where, f"law.solver.adaptive_rho is {sol.get('adaptive_rho')!r}: OSQP's embedded law has a fixed "
                          "rho (an adaptive one by solve time would make the iterates machine dependent)")
    snap = (law_d.get("embedded") or {}).get("snap_V") if isinstance(law_d.get("embedded"), dict) else None
    eps_p0 = float(sol.get("eps_abs", 0.0)) + float(sol.get("eps_rel", 0.0)) * max(abs(law.umin), abs(law.umax))
    if not (isinstance(snap, (int, float)) and 0.0 <= snap <= eps_p0 * (1 + 1e-9)):
        cx.problem(where, f"law.embedded.snap_V is {snap!r}: the tolerances here allow a QP plan entry to be put on a "
                          f"limit from at most OSQP's primal tolerance {eps_p0:.3g} V away")
    if sol.get("scaled_termination") is not False:
        cx.problem(where, f"law.solver.scaled_termination is {sol.get('scaled_termination')!r}: the tolerances here "
                          "assume OSQP's termination test on the unscaled residuals")
    for k in ("eps_abs", "eps_rel"):
        if not isinstance(sol.get(k), (int, float)) or not 0 < float(sol[k]) <= 1e-2:
            cx.problem(where, f"law.solver.{k} = {sol.get(k)!r} is no usable termination tolerance")
    _check_rho_choice(cx, scenarios, law_d, sol, where)
    if c.get("osqp_settings") is not None and dict(c["osqp_settings"]) != sol:
        diff = sorted(k for k in set(sol) | set(c["osqp_settings"]) if sol.get(k) != c["osqp_settings"].get(k))
        cx.problem(where, f"controller.osqp_settings and law.solver differ in {diff}")
    # prediction model: same transfer function as the nominal plant
    f = freq_grid(Ts)
    z = np.exp(2j * math.pi * f * Ts)
    Gm = ss_response(law.A, law.B, law.C, 0.0, z)
    Gp = polyresp(nominal.num, nominal.den, z)
    d = float(np.max(np.abs(Gm - Gp)) / np.max(np.abs(Gp)))
    _record("mpc prediction model vs plant", 0.0, d, cx.name, where)
    if d > CONSISTENCY_RTOL or nominal.feedthrough != 0.0:
        cx.fail(where, "prediction model C(zI-A)^-1 B vs plant G(z), max|diff|/max|G|", d, 0.0,
                f"tol {CONSISTENCY_RTOL:g}")
    # observer on [x; d]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = law.A
    Aa[n, n] = 1.0
    for what, mine, theirs in (("observer.A = [A 0; 0 1]", Aa, law.Aa),
                               ("observer.B = [B; 0]", np.concatenate([law.B, [0.0]]), law.Ba),
                               ("observer.C = [C 1]", np.concatenate([law.C, [1.0]]), law.Ca)):
        dd = float(np.max(np.abs(mine - theirs)))
        if dd > 1e-12 * max(1.0, float(np.max(np.abs(mine)))):
            cx.fail(where, what, dd, 0.0, "max |difference|")
    Eo = law.Aa @ (np.eye(n + 1) - np.outer(law.M, law.Ca))
    ro = float(np.max(np.abs(np.linalg.eigvals(Eo))))
    if not ro < 1:
        cx.fail(where, "observer error dynamics max |eig|", ro, "< 1")
    # weights
    for nm_, M_ in (("Q", law.Q), ("P", law.P)):
        if float(np.max(np.abs(M_ - M_.T))) > 1e-9 * max(1.0, float(np.max(np.abs(M_)))):
            cx.problem(where, f"{nm_} is not symmetric")
        ev = np.linalg.eigvalsh(0.5 * (M_ + M_.T))
        if ev[0] < -1e-9 * max(1.0, abs(ev[-1])):
            cx.fail(where, f"{nm_} smallest eigenvalue", float(ev[0]), ">= 0")
    if str(c.get("terminal_cost", "")).upper() == "DARE":
        P, A, B, Q, R = law.P, law.A, law.B.reshape(-1, 1), law.Q, max(law.rho, 1e-12)
        res = A.T @ P @ A - P - (A.T @ P @ B) @ (B.T @ P @ A) / (R + (B.T @ P @ B).item()) + Q
        rr = float(np.max(np.abs(res)) / max(np.max(np.abs(P)), 1e-300))
        _record("mpc P DARE residual", 0.0, rr, cx.name, where)
        if rr > 1e-8:
            cx.fail(where, "terminal weight P: DARE residual / max|P|", rr, 0.0, "tol 1e-8")
    for key, val in (("rho", law.rho), ("sigma", law.sigma), ("horizon", law.N)):
        if key in c:
            cx.close(where, f"law.{key} vs controller.{key}", val, c[key], rtol=1e-12, atol=0)
    if "q" in c:
        qc = float(c["q"])
        Qw = qc * np.outer(law.C, law.C)
        dq = float(np.max(np.abs(law.Q - Qw))) / max(float(np.max(np.abs(Qw))), 1e-300)
        if dq > 1e-9:
            cx.fail(where, "law.Q vs controller.q C'C (max |diff| / max|q C'C|)", dq, 0.0, "tol 1e-9")
    cx.close(where, "law.u_min (spec actuator)", law.umin, spec.u_min, rtol=0, atol=0)
    cx.close(where, "law.u_max (spec actuator)", law.umax, spec.u_max, rtol=0, atol=0)
    slew_spec = spec.controller.get("slew_max")
    slew_spec = None if slew_spec is None else quantity(slew_spec, "V/s")
    if (slew_spec is None) != (law.slew is None) or (slew_spec is not None and
                                                       not math.isclose(slew_spec, law.slew, rel_tol=1e-12)):
        cx.fail(where, "law.slew_max_V_per_s vs spec controller.slew_max", law.slew, slew_spec)
    # unconstrained law vs the certificate's linear controller (num/den and state_space, both inputs)
    Al, Brl, Byl, Cl, Drl, Dyl = law.linear_equivalent()
    lin = Controller(Al, Brl, Byl, Cl, Drl, Dyl, np.zeros(Al.shape[0]), True)
    _check_consistency(cx, lin, c["num"], c["den"], Ts, "the law's unconstrained linear equivalent")
    _check_consistency(cx, lin, None, None, Ts, "the law's unconstrained linear equivalent (y_m -> u)", other=ctrl)
    lin_r = Controller(Al, Brl, -Brl, Cl, Drl, -Drl, np.zeros(Al.shape[0]), True)
    ctrl_r = Controller(ctrl.A, ctrl.Br, -ctrl.Br, ctrl.C, ctrl.Dr, -ctrl.Dr, ctrl.Baw, True)
    _check_consistency(cx, lin_r, None, None, Ts, "the law's unconstrained linear equivalent (r -> u)", other=ctrl_r)
    # condensing self-test: the condensed unconstrained minimiser vs the cost written out as in
    # the contract, at a random point (numerical gradient of the explicit cost must vanish)
    rng = np.random.default_rng(12345)
    x0, s, up = rng.normal(size=n) * 0.1, 0.3, 0.5
    U = law.unconstrained(x0, s, up)
    gJ = _explicit_cost_gradient(law, x0, s, up, U)
    gsc = max(1.0, float(np.max(np.abs(2 * law.Ht @ U))))
    if float(np.max(np.abs(gJ))) > 1e-8 * gsc:
        cx.problem(where, f"checker self-test: condensed minimiser is not stationary for the explicit cost "
                          f"(|grad| {float(np.max(np.abs(gJ))):.3g})")
    return law


def _positive(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def _check_rho_choice(cx: _Ctx, scen: list, law_d: dict, sol: dict, where: str) -> None:
    """OSQP's rho: the design's, any positive number, stated alike in ``law.solver`` and ``law.embedded.rho``;
    the choice its record states re-derived from the record's own figures and the scenarios' metrics."""
    rho = sol.get("rho")
    if not _positive(rho):
        cx.problem(where, f"law.solver.rho is {rho!r}: OSQP's ADMM step must be a positive number (the QP error "
                          "bound holds for rho > 0 only)")
        return
    emb = law_d.get("embedded") if isinstance(law_d.get("embedded"), dict) else {}
    rec = emb.get("rho")
    if not isinstance(rec, dict):
        cx.problem(where, "law.embedded.rho is missing: the law states its rho and how it was chosen")
        return
    cx.close(where, "law.embedded.rho.value vs law.solver.rho", rec.get("value"), rho, rtol=1e-9, atol=0)
    cands = rec.get("candidates")
    if cands is None:
        return  # a rho given, not chosen: any positive rho is the law's
    grid = rec.get("grid")
    if not (isinstance(grid, list) and grid and all(_positive(g) for g in grid)):
        cx.problem(where, f"law.embedded.rho.grid is {grid!r}: a list of positive rhos")
        return
    solves = sum(int((s.get("metrics") or {}).get("qp_solves", 0)) for s in scen)
    worst = max([int((s.get("metrics") or {}).get("qp_iterations_max", 0)) for s in scen] or [0])
    complete = [e for e in cands if isinstance(e, dict) and "qp_iterations_max" in e]
    stopped = [e for e in cands if isinstance(e, dict) and "qp_iterations_max_above" in e]
    if len(complete) + len(stopped) != len(cands) or not complete:
        cx.problem(where, "law.embedded.rho.candidates: every entry has qp_iterations_max (a complete run) or "
                          "qp_iterations_max_above (a run stopped early), and one at least is complete")
        return
    for e in cands:
        if not any(_positive(e.get("rho")) and math.isclose(float(e["rho"]), float(g), rel_tol=1e-9) for g in grid):
            cx.problem(where, f"law.embedded.rho.candidates: rho {e.get('rho')!r} is not on the grid")
            return
    if scen and solves == 0:
        # closed form everywhere: no QP to choose a rho by; the law keeps OSQP's default
        cx.close(where, "law.solver.rho with no QP sample (OSQP's default)", rho, 0.1, rtol=1e-9, atol=0)
        return

    def pos(e):
        return min(range(len(grid)), key=lambda i: abs(math.log(float(grid[i]) / float(e["rho"]))))
    best = min(complete, key=lambda e: (int(e["qp_iterations_max"]), int(e.get("qp_iterations_total", 0)), pos(e)))
    cx.close(where, "law.solver.rho vs the rho its record's rule chooses (fewest worst-case iterations, then total, "
                    "then grid order)", rho, float(best["rho"]), rtol=1e-9, atol=0)
    for e in stopped:
        if int(e["qp_iterations_max_above"]) < int(best["qp_iterations_max"]):
            cx.fail(where, f"law.embedded.rho: rho {e['rho']!r} was stopped above "
                           f"{e['qp_iterations_max_above']} iterations, fewer than the chosen rho's worst case",
                    int(e["qp_iterations_max_above"]), int(best["qp_iterations_max"]), "above >= chosen worst")
    if scen:
        cx.equal(where, "the chosen rho's qp_iterations_max vs the scenarios' (metrics.qp_iterations_max)",
                 int(best["qp_iterations_max"]), worst)
        cx.equal(where, "the chosen rho's qp_solves vs the scenarios' (metrics.qp_solves)",
                 int(best.get("qp_solves", -1)), solves)


def _explicit_cost_gradient(law: MPCLaw, x0, s: float, u_prev: float, U) -> np.ndarray:
    """Gradient of the contract's cost written out term by term (adjoint recursion), at U."""
    N = law.N
    xs, us = law.tx * s, law.tu * s
    X = [np.asarray(x0, float)]
    for k in range(N):
        X.append(law.A @ X[-1] + law.B * U[k])
    lam = 2 * law.P @ (X[N] - xs)       # dJ/dx_N
    g = np.zeros(N)
    for k in range(N - 1, -1, -1):
        g[k] = float(law.B @ lam) + 2 * law.rho * (U[k] - us)
        prev = U[k - 1] if k > 0 else u_prev
        g[k] += 2 * law.sigma * (U[k] - prev)
        if k + 1 < N:
            g[k] -= 2 * law.sigma * (U[k + 1] - U[k])
        if k >= 1:
            lam = law.A.T @ lam + 2 * law.Q @ (X[k] - xs)
    return g


_SESSION_OUT = None  # per-process directory for synth's trajectories (never reused across runs)


def _get_trajectories(cx: _Ctx, cert: dict, root: Path, trajectory_dir, synth_out_dir, cert_path=None,
                      spec_file=None):
    """Directory of synth's CSVs of this very certificate (see :func:`mpc_trajectories`).

    ``trajectory_dir`` if given; else ``synth verify`` re-simulates the certificate file being
    checked (``--controllers`` its directory, or a copy named ``<spec stem>.json``), cached per
    process by the hashes of the spec file and of the certificate file.  Nothing of ``build/`` is
    reused.  With an older synth (no ``verify --out``) ``compile`` runs instead, and its CSVs are used
    only if the controller it designed is this certificate's.
    """
    if trajectory_dir is not None:
        return Path(trajectory_dir)
    import shutil
    import tempfile
    spec_file = Path(spec_file) if spec_file is not None else root / cert["spec"]
    stem = spec_file.stem
    cert_bytes = Path(cert_path).read_bytes() if cert_path is not None else json.dumps(cert).encode()
    key = hashlib.sha256(sha256_file(spec_file).encode() + hashlib.sha256(cert_bytes).hexdigest().encode()) \
        .hexdigest()[:16]
    global _SESSION_OUT
    if synth_out_dir is None and _SESSION_OUT is None:
        _SESSION_OUT = Path(tempfile.mkdtemp(prefix="independent-checker-synth-"))
    base = Path(synth_out_dir) if synth_out_dir else _SESSION_OUT
    out = base / key
    out.mkdir(parents=True, exist_ok=True)
    ctl = out / "controllers"
    ctl.mkdir(exist_ok=True)
    (ctl / f"{stem}.json").write_bytes(cert_bytes)
    try:
        d = mpc_trajectories(str(spec_file), out, root, controllers=ctl)
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
        cx.problem("mpc replay", f"could not get synth's trajectories: {exc}")
        return False
    wc_file = d / "controller.json"
    if wc_file.is_file():           # compile fallback: a fresh design, usable only if it is this one
        try:
            wc = load_json(wc_file).get("controller", {})
        except (OSError, ValueError):
            wc = {}
        mine = cert.get("controller", {})
        keys = ["law"] if ("law" in wc and "law" in mine) else ["num", "den", "horizon", "q", "rho", "sigma"]
        diff = [k for k in keys if json.dumps(wc.get(k), sort_keys=True) != json.dumps(mine.get(k), sort_keys=True)]
        if diff:
            shutil.rmtree(d, ignore_errors=True)
            cx.problem("mpc replay", f"synth's trajectories are of a different controller than this certificate's "
                                     f"(differs in controller {diff}): not replayed")
            return False
    return d


def _check_mpc_scenario_without_law(cx: _Ctx, nm: str, sc: ScenarioSpec, spec: SpecData, pm: PlantModel,
                                    ctrl: Controller, cs: dict) -> bool:
    """Without the law only scenarios that never needed a QP can be checked (the linear law is exact)."""
    met = cs.get("metrics") or {}
    if met.get("qp_solves", 1) != 0:
        return bool(cs.get("passed"))
    y, u, uc = simulate_loop(pm, ctrl, sc.r, sc.d, sc.noise, spec.u_min, spec.u_max)
    _stepinfo_cross_check(cx, nm, sc, spec, pm, ctrl, y, u)
    extra = {}
    if "qp_failures" in {r.get("name") for r in cs.get("requirements") or []}:
        extra[("qp_failures", None)] = (0.0, 0.0, "max")
    return _compare_scenario(cx, nm, sc, spec, pm, y, u, uc, cs, {}, extra_reqs=extra)


def _check_mpc_scenario(cx: _Ctx, nm: str, sc: ScenarioSpec, spec: SpecData, pm: PlantModel, law: MPCLaw, cs: dict,
                        traj, qp_budget: int, c: dict, entailed=None, unexcused: list | None = None) -> bool:
    """Replay synth's trajectory through the checker's law, then re-simulate the loop with it."""
    met = cs.get("metrics") or {}
    fallback = set(int(k) for k in (met.get("qp_fallback_samples") or []))
    settings = dict(c.get("osqp_settings") or {})
    settings.update({k: v for k, v in law.solver.items() if k in ("eps_abs", "eps_rel", "rho")})
    stats = cx.report.stats.setdefault("mpc", {"max_du": 0.0, "max_ratio": 0.0, "clarabel": 0, "active_set": 0,
                                               "max_as_vs_clarabel": 0.0, "max_tol": 0.0})
    n_fail = 0
    csv_y = csv_u = None
    if traj:
        path = Path(traj) / f"{nm}.csv"
        if not path.is_file():
            path = Path(traj) / (cs.get("csv") or f"{nm}.csv")
        if not path.is_file():
            cx.problem(nm, f"synth wrote no trajectory {path}")
        else:
            T = read_csv(path)
            if len(T["u"]) != sc.N:
                cx.fail(nm, "CSV samples", len(T["u"]), sc.N)
            else:
                csv_y, csv_u = T["y"], T["u"]
                dig = T["digits"]
                ulp = 0.5 * 10.0 ** (1 - dig)   # relative rounding of the CSV
                for k in range(sc.N):
                    if abs(T["r"][k] - sc.r[k]) > ulp * abs(sc.r[k]) + 1e-15:
                        cx.fail(nm, f"CSV r[{k}]", sc.r[k], T["r"][k])
                        break
                n_fail = _replay(cx, nm, sc, law, csv_y, csv_u, fallback, settings, ulp, qp_budget, stats)
                # metrics of synth's own trajectory, by the checker's definitions: tight tolerance
                # (the CSV rounding, relative ulp, enters the metrics at that level, far below RTOL),
                # except that a CSV written with fewer than 16 digits cannot tell whether u is within
                # 1e-12 of a limit: samples within its rounding of a limit are ambiguous for the count
                ctol = {}
                if dig < 16:
                    band = 2 * ulp * max(abs(spec.u_min), abs(spec.u_max)) + 1e-12
                    amb = sum(1 for v in csv_u if min(abs(v - spec.u_min), abs(v - spec.u_max)) <= band)
                    ctol = {"saturated_fraction": amb / sc.N + 1e-15, "saturated_time_s": amb * pm.Ts + 1e-12}
                _compare_scenario(cx, f"{nm} (synth CSV)", sc, spec, pm, csv_y, csv_u,
                                  T.get("u_cmd", csv_u), _strip_reqs(cs), entailed, tol=ctol)
    # closed loop with the checker's law
    y, u, uc, qp_samples, ambiguous = _mpc_closed_loop(law, pm, sc, spec, fallback)
    tol = _mpc_metric_tolerances(sc, spec, y, u, csv_y, csv_u if csv_y is not None else None, law, cert=cx.name)
    extra = {("qp_failures", None): (float(len(fallback)), 0.0, "max")}
    if "qp_solves" in met:
        dq = abs(qp_samples - int(met["qp_solves"]))
        _record("qp_solves (count)", qp_samples, met["qp_solves"], cx.name, nm)
        if dq > ambiguous:
            cx.fail(nm, "qp_solves (samples where the unconstrained plan violates a bound)", qp_samples,
                    met["qp_solves"], f"{ambiguous} borderline samples")
    if "qp_failures" in met:
        cx.equal(nm, "qp_failures vs len(qp_fallback_samples)", len(fallback) if "qp_fallback_samples" in met
                 else met["qp_failures"], met["qp_failures"])
    ok = _compare_scenario(cx, nm, sc, spec, pm, y, u, uc, cs, entailed, tol=tol, extra_reqs=extra,
                           unexcused=unexcused)
    if qp_samples == 0:
        # no bound was ever active: the law is the linear controller of state_space
        ctrl = controller_from_cert(c["state_space"])
        _stepinfo_cross_check(cx, nm, sc, spec, pm, ctrl, y, u)
    return ok and n_fail == 0


def _strip_reqs(cs: dict) -> dict:
    d = dict(cs)
    d["requirements"] = [r for r in cs.get("requirements") or [] if r.get("name") not in ("qp_failures",)]
    d.pop("passed", None)
    m = dict(cs.get("metrics") or {})
    d["metrics"] = m
    return d


def _replay(cx: _Ctx, nm: str, sc: ScenarioSpec, law: MPCLaw, ys, us, fallback: set, settings: dict, ulp: float,
            qp_budget: int, stats: dict) -> int:
    """Feed synth's measurements into the checker's observer and compare u sample by sample.

    Tolerance per sample: rounding of the unconstrained map, plus the OSQP bound of
    :meth:`MPCLaw.osqp_tolerance` where a bound is (nearly) active, plus the CSV rounding propagated
    through the observer and the law (l1 norms of the replay's impulse responses times the rounding
    of y and u).

    The observer runs on synth's y and applied u, so its estimates, the unconstrained plans, their bound
    violations and rounding tolerances do not depend on the replay's own u: they are computed for every
    sample first (the observer's recursion, then the law's affine map as one matrix product). The QP and
    the near-bound samples are then solved in sample order (the active set warm-started from the previous
    sample's plan), and every sample's u compared at once.
    """
    n = law.n
    N = sc.N
    # CSV rounding propagated: ulp * (|h_y|_1 max|y| + |h_u|_1 max|u| + max|u|)
    hy, hu = _replay_l1(law)
    ymax = max(abs(v) for v in ys) if ys else 0.0
    umax_abs = max(abs(v) for v in us) if us else 0.0
    tol_csv = ulp * (hy * ymax + hu * umax_abs + umax_abs) * 2.0
    stats.setdefault("budget_used", 0)
    ym = np.asarray(ys, float)[:N] + np.asarray(sc.noise, float)[:N]
    ua = np.asarray(us, float)[:N]
    # the observer on synth's measurements and applied voltages (law.filter, law.advance), compiled
    XF = mpc_kernels.observer_run(law.Aa, law.Ba, law.Ca, law.M, ym, ua)
    X0 = XF[:, :n]
    S = np.asarray(sc.r, float)[:N] - XF[:, n]
    UP = np.concatenate([[0.0], ua[:-1]])  # u_prev: the previous applied voltage (0 at rest)
    U_all = X0 @ law.Kx.T + S[:, None] * law.Ks[None, :] + UP[:, None] * law.Kp[None, :]
    viol = np.maximum(U_all.max(axis=1) - law.umax, law.umin - U_all.min(axis=1))
    if law.slew is not None:
        dU = np.diff(np.concatenate([UP[:, None], U_all], axis=1), axis=1)
        viol = np.maximum(viol, np.abs(dU).max(axis=1) - law.slew * law.Ts)
    mag = np.abs(X0) @ law.Kx_abs[0] + law.Ks_abs[0] * np.abs(S) + law.Kp_abs[0] * np.abs(UP)
    tol = 1e-12 + 100.0 * min(law.cond, 1e12) * 2.2e-16 * np.maximum(mag, 1.0) + tol_csv
    u0 = U_all[:, 0].copy()
    plan = None  # the previous sample's plan (the active set's warm start)
    for k in np.flatnonzero(viol > -1e-6):
        x0, s_, u_prev = X0[k], float(S[k]), float(UP[k])
        U = U_all[k]
        if k == 0 or plan is None or plan[0] != k - 1:
            prev = U_all[k - 1] if k else None
        else:
            prev = plan[1]
        if viol[k] > 1e-12:
            U, extra = _replay_qp(cx, nm, law, x0, s_, u_prev, U, prev, settings, qp_budget, stats, int(k))
            tol[k] += extra
        else:
            # feasible but close to a bound: OSQP may have been called by synth with a differently
            # rounded plan; the QP's solution is then U itself, up to OSQP's tolerance
            tol[k] += law.osqp_tolerance(U, x0, s_, u_prev, settings)
        u0[k] = float(U[0])
        plan = (int(k), U)
    uk = np.minimum(np.maximum(u0, law.umin), law.umax)
    du = np.abs(uk - ua)
    check = np.ones(N, bool)
    check[[k for k in fallback if 0 <= k < N]] = False
    check &= ~np.isnan(du)  # as the comparisons of a NaN: neither a failure nor a statistic
    qp = check & (viol > 1e-12)
    free = check & ~(viol > 1e-12)
    if qp.any():
        stats["qp_du_gt_1e-9"] = stats.get("qp_du_gt_1e-9", 0) + int(np.count_nonzero(du[qp] > 1e-9))
        stats["qp_max_du"] = max(stats.get("qp_max_du", 0.0), float(du[qp].max()))
    if free.any():
        stats["free_max_du"] = max(stats.get("free_max_du", 0.0), float(du[free].max()))
    worst = (0.0, 0.0, -1)
    if check.any():
        stats["max_du"] = max(stats["max_du"], float(du[check].max()))
        stats["max_tol"] = max(stats["max_tol"], float(tol[check].max()))
        pos = check & (tol > 0)
        if pos.any():
            stats["max_ratio"] = max(stats["max_ratio"], float((du[pos] / tol[pos]).max()))
        dd = np.where(check, du, -1.0)
        kw = int(np.argmax(dd))
        if dd[kw] > 0.0:
            worst = (float(du[kw]), float(tol[kw]), kw)
    bad = np.flatnonzero(check & (du > tol))
    for k in bad[:3]:
        cx.fail(nm, f"MPC u[{k}] (replay of synth's y through the checker's law, QP by "
                    f"{'exact active set / CLARABEL' if viol[k] > 1e-12 else 'unconstrained minimiser'})",
                float(uk[k]), us[k], f"|diff| {du[k]:.3g} V > tol {tol[k]:.3g} V", label="synth's CSV")
    n_fail = int(bad.size)
    _record("MPC replay u (V)", worst[0], 0.0, cx.name, f"{nm} sample {worst[2]} (tol {worst[1]:.3g})")
    if n_fail > 3:
        cx.problem(nm, f"MPC replay: {n_fail} samples in all outside the tolerance")
    return n_fail


def _replay_qp(cx: _Ctx, nm: str, law: MPCLaw, x0, s: float, u_prev: float, U, plan_guess, settings: dict,
               qp_budget: int, stats: dict, k: int) -> tuple:
    """The plan of a replayed sample whose unconstrained plan ``U`` misses a bound, and its tolerance beyond the
    unconstrained map's rounding: the exact active-set solution (certified by its KKT conditions: the unique
    minimiser), cross-checked by CLARABEL at every QP sample of the first scenario where a bound is active (up
    to the budget), then at every 10th, and the reference wherever the active set finds no KKT point."""
    Ua = law.qp_active_set(x0, s, u_prev, plan_guess if plan_guess is not None else np.clip(U, law.umin, law.umax))
    stats["qp_seen"] = stats.get("qp_seen", 0) + 1
    full = stats.get("clarabel_every_sample_of") in (None, nm) and stats["budget_used"] < qp_budget
    use_cl = full or Ua is None or stats["qp_seen"] % 10 == 0
    if full:
        stats["clarabel_every_sample_of"] = nm
    # CLARABEL stops at 1e-12 gap/feasibility: its own error is bounded like OSQP's with
    # eps_abs = eps_rel = 1e-10 (100 x its tolerances, for cvxpy's rescaling)
    cl_tol = None
    if use_cl:
        Uc = law.qp_clarabel(x0, s, u_prev)
        stats["budget_used"] += 1
        stats["clarabel"] += 1
        cl_tol = law.osqp_tolerance(Uc, x0, s, u_prev, {"eps_abs": 1e-10, "eps_rel": 1e-10})
        if Ua is not None:
            # self-test of the active set: each solution's distance to the unique minimiser is
            # bounded by its own residual (MPCLaw.error_bound, a proof, no solver tolerance trusted)
            dac = abs(float(Ua[0] - Uc[0]))
            gap, rgap = law.optimality_gap(Ua, x0, s, u_prev)
            eb = law.distance_bound(Ua, Uc, x0, s, u_prev)
            stats["max_as_vs_clarabel"] = max(stats["max_as_vs_clarabel"], dac)
            stats["max_selftest_bound"] = max(stats.get("max_selftest_bound", 0.0), eb)
            stats["max_selftest_ratio"] = max(stats.get("max_selftest_ratio", 0.0), dac / eb if eb > 0 else
                                              (0.0 if dac == 0 else math.inf))
            stats["max_as_vs_clarabel_over_cl_tol"] = max(stats.get("max_as_vs_clarabel_over_cl_tol", 0.0),
                                                          dac / cl_tol if cl_tol > 0 else math.inf)
            if gap > rgap:
                cx.problem(nm, f"checker self-test at sample {k}: the active-set solution's Frank-Wolfe gap "
                               f"{gap:.3g} exceeds its rounding {rgap:.3g}: it is not the QP's minimiser")
            if dac > eb:
                cx.problem(nm, f"checker self-test at sample {k}: active-set and CLARABEL u_0 differ by "
                               f"{dac:.3g} V > {eb:.3g} V, the bound their objective values prove")
            elif dac > cl_tol:
                # CLARABEL's termination tolerances apply to cvxpy's equilibrated conic form and
                # prove no bound on u_0; the estimate cl_tol is information (the replay against
                # synth's OSQP, ~1e-12 V, is the tight cross-check of the active-set solutions)
                stats["clarabel_beyond_estimate"] = stats.get("clarabel_beyond_estimate", 0) + 1
                if stats["clarabel_beyond_estimate"] == 1:
                    cx.report.notes.append(
                        f"{nm} sample {k}: CLARABEL's u_0 is {dac:.3g} V from the KKT-certified active-set "
                        f"solution, beyond the estimate {cl_tol:.3g} V of its accuracy (within the proven "
                        f"{eb:.3g} V)")
    extra = 0.0
    if Ua is not None:
        stats["active_set"] += 1
        U = Ua
    else:
        U = Uc
        extra += cl_tol
    return U, extra + law.osqp_tolerance(U, x0, s, u_prev, settings)


def _replay_l1(law: MPCLaw) -> tuple:
    """l1 norms of u_0's impulse responses to y and to the applied u in the replay (unconstrained law); computed
    once per law (every scenario of a certificate replays the same one)."""
    if law._l1 is None:
        law._l1 = _impulse_l1(law)
    return law._l1


def _impulse_l1(law: MPCLaw) -> tuple:
    n = law.n
    E = np.eye(n + 1) - np.outer(law.M, law.Ca)
    kf = np.concatenate([law.Kx[0], [-law.Ks[0]]])
    # state xa; inputs y (through xf) and u_applied (into xa' and as u_prev)
    Ar = law.Aa @ E
    By = law.Aa @ law.M
    Bu = law.Ba
    Cr = kf @ E
    Dy = float(kf @ law.M)
    hy = abs(Dy)
    hu = abs(float(law.Kp[0]))     # u_prev enters u_0 directly one sample later
    xy, xu = By.copy(), Bu.copy()
    for _ in range(20000):
        a, b = abs(float(Cr @ xy)), abs(float(Cr @ xu))
        hy += a
        hu += b
        xy, xu = Ar @ xy, Ar @ xu
        if max(np.max(np.abs(xy)), np.max(np.abs(xu))) < 1e-14 * max(hy, hu, 1.0):
            break
    return hy, hu


def _mpc_closed_loop(law: MPCLaw, pm: PlantModel, sc: ScenarioSpec, spec: SpecData, fallback: set) -> tuple:
    """Closed loop with the checker's law: exact QP (KKT-certified active set, CLARABEL if that fails).

    The samples whose unconstrained plan meets no bound run compiled (:func:`mpc_kernels.free_run`); each other
    sample is solved here, in the order of the loop.
    """
    a, beta, Dp = observable_form(pm.num, pm.den)
    n_p = len(a)
    N = sc.N
    x = np.zeros(n_p)
    a_, beta_ = np.asarray(a, float).reshape(n_p), np.asarray(beta, float).reshape(n_p)
    m = law.n + 1
    state = np.zeros(m + 2)  # [xa, u_prev, ambiguous samples]
    plan = np.zeros(law.N)
    r, dist, noise = (np.asarray(v, float)[:N] for v in (sc.r, sc.d, sc.noise))
    Y, Uo = np.zeros(N), np.zeros(N)
    slew_ts = -1.0 if law.slew is None else law.slew * law.Ts
    qp_samples = 0
    k = 0
    while k < N:
        k = mpc_kernels.free_run(k, r, dist, noise, a_, beta_, x, law.Aa, law.Ba, law.Ca, law.M, law.Kx, law.Ks,
                                 law.Kp, law.umin, law.umax, slew_ts, state, plan, Y, Uo)
        if k >= N:
            break
        # a sample whose unconstrained plan meets a bound: its QP (or, within 1e-12 of a bound, the clip)
        xa, u_prev = state[:m].copy(), float(state[m])
        y = (float(x[0]) if n_p else 0.0) + float(dist[k])
        xf = law.filter(xa, y + float(noise[k]))
        x0, s = xf[:law.n], float(r[k]) - xf[law.n]
        U = law.unconstrained(x0, s, u_prev)
        viol = law.violation(U, u_prev)
        if abs(viol - 1e-12) < 1e-9:
            state[m + 1] += 1
        if viol > 1e-12:
            qp_samples += 1
            if k in fallback:
                U = np.concatenate([plan[1:], plan[-1:]])
            else:
                Ua = law.qp_active_set(x0, s, u_prev, np.clip(plan, law.umin, law.umax))
                U = Ua if Ua is not None else law.qp_clarabel(x0, s, u_prev)
        u = min(max(float(U[0]), law.umin), law.umax)
        plan[:] = U
        # plant update (observable form), y uses no feedthrough (MPC needs a strictly proper plant)
        if n_p:
            xo = float(x[0])
            x[:] = [-a_[i] * xo + (x[i + 1] if i + 1 < n_p else 0.0) + beta_[i] * u for i in range(n_p)]
        state[:m] = law.advance(xf, u)
        state[m] = u
        Y[k], Uo[k] = y, u
        k += 1
    Y, Uo = Y.tolist(), Uo.tolist()
    return Y, Uo, list(Uo), qp_samples, int(state[m + 1])


def _mpc_metric_tolerances(sc: ScenarioSpec, spec: SpecData, y, u, csv_y, csv_u, law: MPCLaw, cert: str = "") -> dict:
    """Tolerances of the metrics of the checker's MPC loop vs the certificate (measured, justified).

    The two loops (synth: OSQP; checker: exact QP) differ by the QP solutions' errors, which the
    replay bounds sample by sample.  Fed back through the plant they make the trajectories differ by
    dy = max |y_checker - y_synth| and du = max |u_checker - u_synth|, measured against synth's CSV.
    Each metric then moves by at most its sensitivity to a dy perturbation: amplitudes in % by
    100 dy/|S|, values by dy, interpolated crossing times by dy / |slope| at the crossing (slope from
    the checker's trajectory, per sample over Ts), counts by the samples within du of a limit.
    Without a CSV no tolerance can be justified and the tight default applies.
    """
    if csv_y is None:
        return {}
    dy0 = max(abs(a - b) for a, b in zip(y, csv_y))
    du0 = max(abs(a - b) for a, b in zip(u, csv_u))
    _record("MPC loop, checker's exact QP vs synth's CSV: max|dy|", dy0, 0.0, cert, sc.name)
    _record("MPC loop, checker's exact QP vs synth's CSV: max|du| (V)", du0, 0.0, cert, sc.name)
    dy = dy0 * 2.0 + 1e-12
    du = du0 * 2.0 + 1e-12
    tol = {"u_max_V": du, "u_min_V": du, "u_cmd_peak_V": du, "voltage": du, "commanded_voltage": du,
           "tracking_error_max": dy, "tracking_error_mean": dy, "tracking_error_rms": dy}
    near = sum(1 for v in u if min(abs(v - spec.u_min), abs(v - spec.u_max)) <= du)
    tol["saturated_fraction"] = near / sc.N + 1e-15
    tol["saturated_time_s"] = near * law.Ts + 1e-12
    vals = _scenario_values(sc, spec, y, u, u, law.Ts)
    Ts = law.Ts
    for ms in vals["steps"]:
        i = ms["step"]
        S = ms["_S"]
        e = ms["_e"]
        tol[("overshoot_pct", i)] = 100 * dy / S + 1e-9
        tol[("undershoot_pct", i)] = 100 * dy / S + 1e-9
        tol[("steady_state_error_pct", i)] = 100 * dy / S + 1e-9
        tol[("final_value", i)] = dy
        tol[("at_s", i)] = 1e-12
        tol[("from", i)] = 1e-12
        tol[("to", i)] = 1e-12
        tol[("window_s", i)] = 1e-12

        def t_sens(j):
            if j is None or j <= 0 or j >= len(e):
                return Ts
            sl = abs(e[j] - e[j - 1]) / Ts
            return min(dy / sl if sl > 0 else Ts, Ts) + 1e-12
        tol[("rise_time_s", i)] = t_sens(ms["_a"]) + t_sens(ms["_b"])
        k = ms["_ts_k"]
        tol[("settling_time_s", i)] = t_sens(k + 1 if k is not None else None)
        # peak time: any sample within 2 dy of the peak could be the maximum of the other loop
        emax = max(e)
        cands = [ms["_tau"][j] for j, v in enumerate(e) if v >= emax - 2 * dy]
        tol[("peak_time_s", i)] = max(abs(t_ - ms["peak_time_s"]) for t_ in cands) + 1e-12
    return tol
