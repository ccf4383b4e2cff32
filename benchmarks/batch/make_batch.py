"""Generate the public PID benchmark batch: plant files in ``plants/`` and one spec per plant.

    python benchmarks/batch/make_batch.py          # rewrite the YAML files (deterministic)
    python benchmarks/batch/make_batch.py --check  # exit 1 when a committed file's content differs from what it
                                                   # would write (numbers to NUMBER_TOLERANCE)

The batch follows the test batch of Astrom and Hagglund (Advanced PID Control, 2006, Sect. 7.2;
"Benchmark systems for PID control", IFAC PID'00): continuous models, discretised by zoh at a
sample time of about a tenth of the plant's fastest relevant time constant or dead time (the
dead time is a whole number of samples).

The judge is external to the engine and to synth: this script imports neither. For every plant
it computes a classical tuning -- SIMC (Skogestad 2003, tau_c = theta, the half rule for the
reduced model, the integrating-process rules) or AMIGO (Astrom and Hagglund 2004/2006, from the
step response's FOTD parameters), whichever applies, the reason in the plant's ``why`` -- writes
it into the spec as ``compare_with`` (so that synth verifies it with the same verifier as the
engine's design) and computes its peak sensitivity Ms here, with its own discretisation (scipy)
and frequency response, to set the spec's ``peak_sensitivity_max``: the classical Ms rounded up at
the third decimal. The engine's design must then meet every requirement, and settle no slower
than the classical design at an Ms no higher than it (to within that rounding).

The numbers are computed in well-conditioned forms: each plant is the cascade of its first- and
second-order factors as a state space (``continuous_plant``; the expanded polynomial of 1/(s + 1)^8
holds its 8-fold pole only to eps^(1/8), and zoh of a transfer function goes back to a polynomial
through the eigenvalues of the sampled matrix), sampled by zoh as a state space; its dead time is a
shift of whole samples (z^-n on a frequency response, a delay line in the loop). Frequency responses
solve (zI - A) x = B per frequency, closed-loop stability is the eigenvalues of the loop's state
matrix and step responses simulate that loop; only the PID's C(z), of degree 2 at most, is a ratio
of polynomials. What is left of round-off differs between machines in the last printed digit, so
``--check`` compares the files' parsed content, and the numbers in them (YAML numbers and those in
texts and comments) to one unit in their last printed digit (``NUMBER_TOLERANCE``).

Generic spec of every family (limits scaled by the plant's time scale ``scale``):
  * unit step of the setpoint at 0.5 scale; the run lasts ``window`` scales after it;
  * settling into a 2 % band within ``settle`` scales (chosen so that the classical design
    meets it, with room), overshoot at most ``overshoot`` (the classical designs are
    error-driven, b = c = 1, and may exceed it; the engine may weight the setpoint: b in [0, 1],
    c = 0), zero steady-state error, phase margin at least ``pm``, Ms at most the classical Ms;
  * actuator +/- U with U the classical design's first-sample voltage (the derivative kick
    Kp + Kd/Tf of the error-driven PID, its largest voltage on a unit step), times 1.5, rounded up
    on the 1-2-5 series: the classical design is never saturated, so its verified response is
    its linear one, as in the published batch.

Engine budget of every spec (``controller.engine``, evaluation counts only): ``screen_s: null`` and
``restarts: 3``. The engine's default screen cuts the global phase's runs 3 s after the step, a
length fitted to the gripper's plants (settling in a fraction of a second); on this batch's slower
plants (settling in 4 to 60 s) the cut runs all look alike, the population's merits coincide and
differential evolution stops after a few generations (measured: 7 of 60 on lags-n4, nmp-a0.2,
osc-zeta0.1), leaving the engine 1.2 to 2.6 times slower than the classical design on five plants.
Whole runs cost little here (a few hundred to two thousand samples), and three independent runs
keep one unlucky seed from deciding a plant (nmp-a0.5: 5.82 s with one run, 4.43 s with three,
against the classical 4.53 s). No requirement depends on the budget.
"""
from __future__ import annotations

import math
import re
import sys
import textwrap
from pathlib import Path

import numpy as np
from scipy import signal
from scipy.optimize import brentq, minimize_scalar

HERE = Path(__file__).resolve().parent
N_FILTER = 10.0  # derivative filter Tf = Td / N for the classical PIDs (Astrom-Hagglund's usual 8-20)
ENGINE = "{screen_s: null, restarts: 3}"  # the batch's engine budget (see the module docstring)


# ---------------------------------------------------------------------------------------------
# plants

def _poly(*factors):
    """Product of polynomials in s (descending coefficients)."""
    p = np.array([1.0])
    for f in factors:
        p = np.polymul(p, np.asarray(f, float))
    return p


def _sections(*sections):
    """A plant's factors (num, den) of first or second order, and its polynomials num, den (their products).

    The polynomials are what the plant file publishes; every computation here starts from the
    factors instead (``continuous_plant``): the coefficients of a high-order product such as
    (s + 1)^8 determine its roots badly (an 8-fold root moves by eps^(1/8) of them), the cascade
    of its factors is exact.
    """
    return dict(sections=[(list(map(float, n)), list(map(float, d))) for n, d in sections],
                num=_poly(*[n for n, _ in sections]), den=_poly(*[d for _, d in sections]))


def _fotd(tau):
    L = round(tau, 10)
    T = round(1.0 - tau, 10)
    Ts = {0.1: 0.01, 0.3: 0.03, 0.5: 0.05, 0.7: 0.025, 0.9: 0.01}[tau]
    return dict(name=f"fotd-tau{tau:g}", family="fotd", formula=f"e^(-{L:g} s)/(1 + {T:g} s)",
                **_sections(([1.0], [T, 1.0])), delay=L, Ts=Ts, open_loop="stable", scale=1.0,
                lags=[T], nmp=[], integrating=False,
                ts_reason=f"Ts = {Ts:g} s: a tenth of min(L, T) = {min(L, T):g} s"
                          + (" rounded so that L is a whole number of samples" if tau == 0.7 else ""))


def _lags(n):
    return dict(name=f"lags-n{n}", family="lags", formula=f"1/(s + 1)^{n}", **_sections(*[([1.0], [1.0, 1.0])] * n),
                delay=0.0, Ts=0.1, open_loop="stable", scale=float(n), lags=[1.0] * n, nmp=[], integrating=False,
                ts_reason="Ts = 0.1 s: a tenth of the time constant 1 s")


def _spread(a):
    Ts = {0.2: 0.004, 0.5: 0.0125}[a]
    taus = [1.0, a, a * a, a ** 3]
    return dict(name=f"spread-a{a:g}", family="spread", formula=f"1/((1 + s)(1 + {a:g} s)(1 + {a * a:g} s)(1 + {a ** 3:g} s))",
                **_sections(*[([1.0], [t, 1.0]) for t in taus]), delay=0.0, Ts=Ts, open_loop="stable",
                scale=float(sum(taus)), lags=taus, nmp=[], integrating=False,
                ts_reason=f"Ts = {Ts:g} s: a tenth of the third time constant {a * a:g} s (the fourth, {a ** 3:g} s, "
                          "only adds to the effective delay)" if a == 0.2 else
                          f"Ts = {Ts:g} s: a tenth of the fastest time constant {a ** 3:g} s")


def _nmp(a):
    Ts = {0.2: 0.02, 0.5: 0.05, 1.0: 0.1}[a]
    return dict(name=f"nmp-a{a:g}", family="nmp", formula=f"(1 - {a:g} s)/(s + 1)^3",
                **_sections(([-a, 1.0], [1.0, 1.0]), ([1.0], [1.0, 1.0]), ([1.0], [1.0, 1.0])), delay=0.0, Ts=Ts,
                open_loop="stable", scale=3.0 + a, lags=[1.0, 1.0, 1.0], nmp=[a], integrating=False,
                ts_reason=f"Ts = {Ts:g} s: a tenth of min(a, 1) s, the zero's and the lags' time constants")


def _intlag(T):
    Ts = {0.1: 0.01, 1.0: 0.1}[T]
    return dict(name=f"int-lag-t{T:g}", family="int-lag", formula=f"1/(s (1 + {T:g} s)^2)",
                **_sections(([1.0], [1.0, 0.0]), ([1.0], [T, 1.0]), ([1.0], [T, 1.0])), delay=0.0, Ts=Ts,
                open_loop="integrating", scale=2.0 * T, lags=[T, T], nmp=[], integrating=True,
                ts_reason=f"Ts = {Ts:g} s: a tenth of the lag T = {T:g} s")


def _intdelay():
    return dict(name="int-delay", family="int-delay", formula="e^(-s)/s", **_sections(([1.0], [1.0, 0.0])), delay=1.0,
                Ts=0.1, open_loop="integrating", scale=1.0, lags=[], nmp=[], integrating=True,
                ts_reason="Ts = 0.1 s: a tenth of the dead time 1 s (10 samples)")


def _osc(zeta):
    return dict(name=f"osc-zeta{zeta:g}", family="osc", formula=f"1/((s + 1)(s^2 + {2 * zeta:g} s + 1))",
                **_sections(([1.0], [1.0, 1.0]), ([1.0], [1.0, 2 * zeta, 1.0])), delay=0.0, Ts=0.1, open_loop="stable",
                scale=1.0 + 1.0 / zeta, lags=None, nmp=[], integrating=False,
                ts_reason="Ts = 0.1 s: a tenth of the time constant 1 s and of 1/omega_n = 1 s")


def _unstable(T):
    Ts = {0.1: 0.01, 0.5: 0.05}[T]
    return dict(name=f"unstable-t{T:g}", family="unstable", formula=f"1/((s - 1)(1 + {T:g} s))",
                **_sections(([1.0], [1.0, -1.0]), ([1.0], [T, 1.0])), delay=0.0, Ts=Ts, open_loop="unstable", scale=T,
                lags=[T], nmp=[], integrating=False, ts_reason=f"Ts = {Ts:g} s: a tenth of the lag T = {T:g} s")


PLANTS = ([_fotd(t) for t in (0.1, 0.3, 0.5, 0.7, 0.9)] + [_lags(n) for n in (3, 4, 8)]
          + [_spread(a) for a in (0.2, 0.5)] + [_nmp(a) for a in (0.2, 0.5, 1.0)] + [_intlag(T) for T in (0.1, 1.0)]
          + [_intdelay()] + [_osc(z) for z in (0.1, 0.5)] + [_unstable(T) for T in (0.1, 0.5)])

# generic spec of each family: times in units of the plant's time scale
FAMILIES = {
    "fotd": dict(title="lag with dead time e^(-sL)/(1 + sT), L + T = 1", scale="L + T (its average residence time)",
                 overshoot=20, pm=45, settle=8.0, window=16.0),
    "lags": dict(title="equal lags 1/(s + 1)^n", scale="n s (its average residence time)", overshoot=20, pm=45,
                 settle=8.0, window=16.0),
    "spread": dict(title="spread lags 1/((1 + s)(1 + a s)(1 + a^2 s)(1 + a^3 s))",
                   scale="1 + a + a^2 + a^3 s (its average residence time)", overshoot=20, pm=45, settle=3.0,
                   window=6.0),
    "nmp": dict(title="non-minimum phase (1 - a s)/(s + 1)^3", scale="3 + a s (its average residence time)",
                overshoot=20, pm=45, settle=6.0, window=10.0),
    "int-lag": dict(title="integrating 1/(s (1 + sT)^2)", scale="2 T (the residence time of its lags)", overshoot=20,
                    pm=45, settle=12.0, window=24.0),
    "int-delay": dict(title="integrating with dead time e^(-s)/s", scale="the dead time", overshoot=20, pm=45,
                      settle=30.0, window=60.0),
    "osc": dict(title="oscillatory 1/((s + 1)(s^2 + 2 zeta s + 1))",
                scale="1 + 1/zeta s (the lag plus the decay time of the complex pair)", overshoot=20, pm=45,
                settle=6.0, window=12.0),
    "unstable": dict(title="unstable 1/((s - 1)(1 + sT))", scale="T (the lag that limits the loop's speed)",
                     overshoot=20, pm=45, settle=30.0, window=60.0),
}


# ---------------------------------------------------------------------------------------------
# classical tunings (no synth)

def _simc(p):
    """SIMC (Skogestad 2003), tau_c = theta: half rule to a first- or second-order model, PI or series PID.

    The loop as implemented is what the half rule reduces: the zero-order hold's Ts/2 and, for a PID,
    the derivative filter Tf = tau_D/N (a small lag) are added to the effective delay theta.
    Returns (Kc, tau_I, tau_D, Tf, description).
    """
    lags = sorted(p["lags"], reverse=True)
    hold = p["Ts"] / 2
    theta0 = p["delay"] + hold
    nmp = sum(p["nmp"])
    if p["integrating"]:
        # the integrator is the (infinitely) slow lag tau_1; k' = 1 (the plants' gain on the integrator)
        if lags:
            tau2 = lags[0] + (lags[1] / 2 if len(lags) > 1 else 0.0)
            tf = tau2 / N_FILTER
            theta = theta0 + (lags[1] / 2 if len(lags) > 1 else 0.0) + sum(lags[2:]) + nmp + tf
            tc = theta
            Kc, tI, tD = 1.0 / (tc + theta), 4 * (tc + theta), tau2
            what = (f"SIMC PID for an integrating process with lag (half rule: k' = 1, tau_2 = {tau2:g} s, theta = "
                    f"{theta:.4g} s with Ts/2 and Tf); tau_c = theta: Kc = 1/(k' (tau_c + theta)), tau_I = 4 (tau_c "
                    "+ theta), tau_D = tau_2")
            return Kc, tI, tD, tf, what
        theta = theta0
        tc = theta
        Kc, tI = 1.0 / (tc + theta), 4 * (tc + theta)
        what = (f"SIMC PI for an integrating process with delay (k' = 1, theta = {theta:.4g} s with Ts/2); tau_c = "
                "theta: Kc = 1/(k' (tau_c + theta)), tau_I = 4 (tau_c + theta)")
        return Kc, tI, 0.0, None, what
    k = 1.0
    # second-order model: tau1, tau2 = T2 + T3/2, theta = theta0 + T3/2 + sum(T4..) + nmp (+ Tf)
    if len(lags) >= 2:
        t1 = lags[0]
        t2 = lags[1] + (lags[2] / 2 if len(lags) > 2 else 0.0)
        tf = t2 / N_FILTER
        th2 = theta0 + (lags[2] / 2 if len(lags) > 2 else 0.0) + sum(lags[3:]) + nmp + tf
        if t2 > th2:
            tc = th2
            Kc, tI, tD = t1 / (k * (tc + th2)), min(t1, 4 * (tc + th2)), t2
            return Kc, tI, tD, tf, (f"SIMC PID (half rule to second order: tau_1 = {t1:g} s, tau_2 = {t2:g} s, "
                                    f"theta = {th2:.4g} s with Ts/2 and Tf; tau_2 > theta, so derivative action); "
                                    "tau_c = theta: Kc = tau_1/(k (tau_c + theta)), tau_I = min(tau_1, 4 (tau_c + "
                                    "theta)), tau_D = tau_2")
        why2 = f"; the second-order model has tau_2 = {t2:g} s <= theta = {th2:.4g} s: no derivative action"
    else:
        why2 = ""
    t1 = lags[0] + (lags[1] / 2 if len(lags) > 1 else 0.0)
    th = theta0 + (lags[1] / 2 if len(lags) > 1 else 0.0) + sum(lags[2:]) + nmp
    tc = th
    Kc, tI = t1 / (k * (tc + th)), min(t1, 4 * (tc + th))
    return Kc, tI, 0.0, None, (f"SIMC PI (half rule to first order: tau_1 = {t1:g} s, theta = {th:.4g} s with "
                               f"Ts/2{why2}); tau_c = theta: Kc = tau_1/(k (tau_c + theta)), tau_I = min(tau_1, 4 "
                               "(tau_c + theta))")


def _fotd_fit(p):
    """K, L, T of the unit step response (AMIGO's step-response parameters): tangent at the steepest point, T63."""
    A, B, C, D = continuous_plant(p)
    t = np.linspace(0.0, 40.0, 400001)
    _, y = signal.step((A, B, C, D), T=t)
    K = float(D[0, 0] - (C @ np.linalg.solve(A, B))[0, 0])  # the DC gain (these plants have no pole at s = 0)
    dy = np.gradient(y, t)
    i = int(np.argmax(dy))
    L = float(t[i] - y[i] / dy[i]) + p["delay"]
    t63 = float(t[np.argmax(y >= 0.63 * K)]) + p["delay"]
    return K, L, t63 - L


def _amigo(p):
    K, L, T = _fotd_fit(p)
    Kp = (0.2 + 0.45 * T / L) / K
    Ti = (0.4 * L + 0.8 * T) / (L + 0.1 * T) * L
    Td = 0.5 * L * T / (0.3 * L + T)
    return Kp, Ti, Td, K, L, T


def _migo_pi(p, ms_max=1.4):
    """MIGO PI (Astrom, Panagopoulos and Hagglund 1998): the largest Ki with Ms <= ms_max, over Kp.

    The design AMIGO's formulas approximate, computed here directly on the sampled plant: for each Kp
    that stabilises the loop alone (0 < Kp < Ku), Ki grows from 0 while the Nyquist curve stays outside
    the circle |1 + L| >= 1/ms_max (so the closed loop stays stable); the pair with the largest Ki wins.
    """
    Ts = p["Ts"]
    pd = discrete_plant(p)
    f = np.unique(np.concatenate([np.logspace(-4, math.log10(0.5 / Ts), 3000), np.linspace(1e-4, 0.5 / Ts, 3000)]))
    z = np.exp(2j * np.pi * f * Ts)
    G = plant_response(pd, f)
    I = Ts / (z - 1.0)
    kis = np.linspace(0.0, 0.5, 1001)[1:]
    best = (0.0, 0.0)
    for Kp in np.linspace(0.0, 1.0, 101):
        if not _stable(_feedback(_delayed(pd), _gain(Kp))[0]):
            continue
        S = np.abs(1.0 / (1.0 + (Kp + kis[:, None] * I[None, :]) * G[None, :])).max(axis=1)
        bad = np.flatnonzero(S > ms_max)
        n_ok = bad[0] if bad.size else kis.size
        if n_ok and kis[n_ok - 1] > best[1]:
            best = (float(Kp), float(kis[n_ok - 1]))
    return best


def classical(p) -> dict:
    """The classical design of plant ``p``: rule, reason, and the parallel gains of synth's zoh PID form."""
    fam = p["family"]
    series = None
    if fam == "osc":
        Kp, Ti, Td, K, L, T = _amigo(p)
        Ki, Kd, Tf = Kp / Ti, Kp * Td, Td / N_FILTER
        rule = "AMIGO PID (step response)"
        what = (f"AMIGO PID from the step response's FOTD parameters K = {K:.4g}, L = {L:.4g} s, T = {T:.4g} s "
                f"(tau = {L / (L + T):.3g}): Kp = (0.2 + 0.45 T/L)/K, Ti = L (0.4 L + 0.8 T)/(L + 0.1 T), "
                "Td = 0.5 L T/(0.3 L + T)")
        why = ("SIMC's half rule needs real time constants and this plant has a complex pair; AMIGO is tuned from "
               "the step response alone and was derived on Astrom and Hagglund's batch of plants like this one "
               "(the frequency-domain AMIGO does not apply: kappa = 1/(K Ku) > 1). AMIGO recommends b = 0 (tau <= 0.5) "
               "and c = 0; compare_with takes an error-driven PID, so it is verified with b = c = 1")
        if not loop_numbers(p, dict(Kp=Kp, Ki=Ki, Kd=Kd, T=Tf))["ms"] < 3.0:
            ams = loop_numbers(p, dict(Kp=Kp, Ki=Ki, Kd=Kd, T=Tf))
            Kp, Ki = _migo_pi(p)
            Kd, Tf = 0.0, None
            rule = "MIGO PI (Ms <= 1.4)"
            what = ("MIGO PI (Astrom, Panagopoulos and Hagglund 1998, the design AMIGO approximates): the largest "
                    "integral gain Ki with Ms <= 1.4, over Kp, on the sampled plant")
            why = (f"with damping {p['formula']} is outside AMIGO's range: its step-response FOTD fit (K = {K:.3g}, "
                   f"L = {L:.3g} s, T = {T:.3g} s) gives a PID with Ms {ams['ms']:.3g} and phase margin "
                   f"{ams['pm']:.2g} deg, and AMIGO's PI does not stabilise the loop; SIMC needs real time constants. "
                   "MIGO is the optimisation AMIGO's rules were fitted to, so it is the classical design that applies")
    elif fam == "unstable":
        T = p["lags"][0]
        # the unstable pole as an integrator k' = k/|tau_1| = 1, the lag split by the half rule
        tau2 = T / 2
        Tf = tau2 / N_FILTER
        theta = T / 2  # not inflated by Ts/2 and Tf: for an unstable plant a larger theta lowers the gain towards
        # the stabilising limit (the rule's detuning direction is reversed), a worse design rather than a safer one
        Kc, tI, tD = 1.0 / (2 * theta), 8 * theta, tau2
        series = (Kc, tI, tD)
        rule = "SIMC PID (unstable pole as integrator)"
        what = (f"SIMC's integrating-process PID with the unstable pole 1/(s - 1) taken as the integrator 1/s "
                f"(k' = 1) and the lag split by the half rule: tau_2 = theta = T/2 = {tau2:g} s (Ts/2 and Tf are not "
                "added to theta here: for an unstable plant a smaller gain is closer to the stabilising limit, not "
                "safer); tau_c = theta: Kc = 1/(2 theta), tau_I = 8 theta, tau_D = tau_2")
        why = ("SIMC has no rule for open-loop unstable plants and AMIGO none either; the integrating-process rule "
               "is SIMC's closest case, valid only when the unstable time constant (1 s) is large against the "
               f"effective delay ({theta:.3g} s), so the comparison is indicative, not a benchmark of a published rule")
        Kp, Ki, Kd = Kc * (1 + tD / tI), Kc / tI, Kc * tD
    else:
        Kc, tI, tD, Tf, what = _simc(p)
        series = (Kc, tI, tD)
        rule = "SIMC PID" if tD > 0 else "SIMC PI"
        why = {"fotd": "a first-order lag with dead time is SIMC's own model",
               "lags": "real lags: SIMC's half rule gives the reduced model analytically",
               "spread": "real lags: SIMC's half rule gives the reduced model analytically",
               "nmp": "real lags and an inverse-response zero, which the half rule adds to the effective delay",
               "int-lag": "integrating: SIMC's integrating-process rules",
               "int-delay": "integrating: SIMC's integrating-process rules"}[fam]
        if fam == "fotd" and p["delay"] > 0.5:
            why += ("; for a delay-dominant plant SIMC gives (nearly) integral control, its known weak spot "
                    "(Grimholt and Skogestad 2018 add tau_D = theta/3; the original 2003 rule is used)")
        Kp, Ki, Kd = Kc * (1 + tD / tI), Kc / tI, Kc * tD
    # back-calculation tracking time (Astrom-Hagglund): sqrt(Ti Td) for a PID, Ti for a PI, the time scale for I only
    if Kd > 0:
        Tt = math.sqrt(Kd / Ki)
    else:
        Tt = Kp / Ki if Kp > 0 else p["scale"]
    Ka = 1.0 / (Ki * Tt)
    return dict(rule=rule, what=what, why=why, Kp=Kp, Ki=Ki, Kd=Kd, T=Tf if Kd > 0 else 0.01, Ka=Ka, series=series)


def step_response(p, c, duration):
    """Unit step of the setpoint at t = 0 through the linear loop (never saturated).

    Parameters
    ----------
    p : dict
        A plant of ``PLANTS``.
    c : dict
        An error-driven PID with the keys ``Kp``, ``Ki``, ``Kd`` and ``T`` (synth's zoh form).
    duration : float
        Length of the run in seconds; the samples are 0, Ts, ... up to it.

    Returns
    -------
    t, y, u : ndarray
        Sample times, the plant's output and the controller's voltage, simulated in state space
        (``closed_loop``) with the plant's dead time as a delay line.
    """
    Ts = p["Ts"]
    n = int(math.floor(duration / Ts + 1e-9)) + 1
    A, B, C, D = closed_loop(p, c)
    _, out, _ = signal.dlsim((A, B, C, D, Ts), np.ones(n))
    return np.arange(n) * Ts, out[:, 0], out[:, 1]


def settling(t, y, band=0.02):
    out = np.flatnonzero(np.abs(y - 1.0) > band)
    return float(t[out[-1] + 1]) if out.size and out[-1] + 1 < t.size else (0.0 if not out.size else math.inf)


# ---------------------------------------------------------------------------------------------
# the classical loop, evaluated here with its own discretisation (no synth)

def continuous_plant(p):
    """The continuous plant of ``p`` (without its dead time) as a state space, the cascade of its factors.

    Parameters
    ----------
    p : dict
        A plant of ``PLANTS``; its ``sections`` are factors (num, den) of first or second order.

    Returns
    -------
    A, B, C, D : ndarray
        A realisation with input u and output y, each factor's controllable canonical form driven by
        the previous one's output. For 1/(s + 1)^8 it is A = -I plus ones below the diagonal: its
        8-fold eigenvalue is exact, where the companion form of the expanded polynomial carries
        it only to eps^(1/8).
    """
    sys_ = _gain(1.0)
    for num, den in p["sections"]:
        sys_ = _series(sys_, tuple(np.atleast_2d(m) for m in signal.tf2ss(num, den)))
    return sys_


def discrete_plant(p):
    """The zoh-sampled plant of ``p``: the state space of ``continuous_plant`` and the dead time in samples.

    Parameters
    ----------
    p : dict
        A plant of ``PLANTS``; its dead time must be a whole number of samples.

    Returns
    -------
    dict
        ``A``, ``B``, ``C``, ``D`` (scipy's zoh of the state space: an exponential of a block-triangular
        matrix, well conditioned, where zoh of the polynomials would go back to a polynomial through
        the eigenvalues), ``delay`` (the dead time in samples: z^-delay multiplies G(z)) and ``Ts``.
    """
    A, B, C, D, _ = signal.cont2discrete(continuous_plant(p), p["Ts"], "zoh")
    n = int(round(p["delay"] / p["Ts"]))
    assert abs(n * p["Ts"] - p["delay"]) < 1e-9, p["name"]
    return dict(A=A, B=B, C=C, D=D, delay=n, Ts=p["Ts"])


def plant_response(pd, f):
    """G(e^(2 pi j f Ts)) of a sampled plant ``pd`` (``discrete_plant``) at the frequencies ``f`` (Hz).

    Solves (zI - A) x = B at each frequency, so no polynomial of the plant is ever formed; the dead
    time multiplies by z^-delay, computed as one exponential.
    """
    f = np.atleast_1d(np.asarray(f, float))
    A, B, C, D = pd["A"], pd["B"], pd["C"], pd["D"]
    w = 2.0 * np.pi * f * pd["Ts"]
    z = np.exp(1j * w)
    G = np.empty(f.size, complex)
    eye = np.eye(A.shape[0])
    for k in range(0, f.size, 8192):  # in chunks: 8192 frequencies of an order-8 plant take 8 MB
        zk = z[k:k + 8192]
        x = np.linalg.solve(zk[:, None, None] * eye - A, np.broadcast_to(B, (zk.size,) + B.shape))
        G[k:k + 8192] = (C @ x)[:, 0, 0] + D[0, 0]
    return G * np.exp(-1j * pd["delay"] * w)


def pid_z(c, Ts):
    """C(z) of synth's zoh form (README: Kp + Ki Ts/(z - 1) + Kd (z - 1)/(T (z - e^(-Ts/T)))).

    Parameters
    ----------
    c : dict
        ``Kp``, ``Ki``, ``Kd`` and (when ``Kd`` is not 0) the filter time ``T``.
    Ts : float
        Sample time.

    Returns
    -------
    num, den : ndarray
        Polynomials in z, of degree 1 (PI) or 2 (PID): low enough that their coefficients are a
        well-conditioned form, so C(z) stays a ratio of polynomials.
    """
    if c["Kd"] == 0:
        return np.array([c["Kp"], c["Ki"] * Ts - c["Kp"]]), np.array([1.0, -1.0])
    a = math.exp(-Ts / c["T"])
    zm1, zma = np.array([1.0, -1.0]), np.array([1.0, -a])
    num = np.polyadd(np.polyadd(c["Kp"] * np.polymul(zm1, zma), c["Ki"] * Ts * zma),
                     c["Kd"] / c["T"] * np.polymul(zm1, zm1))
    return num, np.polymul(zm1, zma)


def _gain(k):
    """A static gain k as a state space without states."""
    return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[float(k)]])


def _series(first, second):
    """u -> ``first`` -> ``second`` -> y: the state of ``first`` and then that of ``second``."""
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    A = np.block([[A1, np.zeros((A1.shape[0], A2.shape[0]))], [B2 @ C1, A2]])
    return A, np.vstack([B1, B2 @ D1]), np.hstack([D2 @ C1, C2]), D2 @ D1


def _delayed(pd):
    """The sampled plant ``pd`` behind its dead time: a delay line of ``delay`` samples, then (A, B, C, D)."""
    n = pd["delay"]
    plant = (pd["A"], pd["B"], pd["C"], pd["D"])
    if n == 0:
        return plant
    line = (np.eye(n, k=-1), np.eye(n, 1), np.eye(1, n, n - 1), np.zeros((1, 1)))
    return _series(line, plant)


def _feedback(plant, ctrl):
    """The loop e = r - y, u = K e, y = P u of two discrete state spaces: r -> (y, u).

    Returns A, B, C, D with the state (plant's, controller's) and the outputs y (row 0) and u (row 1).
    """
    Ap, Bp, Cp, Dp = plant
    Ak, Bk, Ck, Dk = ctrl
    q = 1.0 / (1.0 + Dk[0, 0] * Dp[0, 0])  # the direct feedthrough's algebraic loop (Dp = 0 for these plants)
    Ux, Uk, Ur = -q * Dk @ Cp, q * Ck, q * Dk  # u = Ux xp + Uk xk + Ur r
    Yx, Yk, Yr = Cp + Dp @ Ux, Dp @ Uk, Dp @ Ur  # y = Yx xp + Yk xk + Yr r
    A = np.block([[Ap + Bp @ Ux, Bp @ Uk], [-Bk @ Yx, Ak - Bk @ Yk]])
    B = np.vstack([Bp @ Ur, Bk @ (1.0 - Yr)])
    return A, B, np.vstack([np.hstack([Yx, Yk]), np.hstack([Ux, Uk])]), np.vstack([Yr, Ur])


def _stable(A) -> bool:
    """Every eigenvalue of the discrete closed-loop matrix A inside the unit circle."""
    return bool(A.size == 0 or np.max(np.abs(np.linalg.eigvals(A))) < 1.0)


def closed_loop(p, c):
    """The classical loop of plant ``p`` and PID ``c`` as a discrete state space, r -> (y, u).

    Parameters
    ----------
    p : dict
        A plant of ``PLANTS``.
    c : dict
        An error-driven PID (``pid_z``), b = c = 1.

    Returns
    -------
    A, B, C, D : ndarray
        State (plant's delay line, plant's, controller's), input r, outputs y (row 0) and u (row 1).
    """
    cn, cd = pid_z(c, p["Ts"])
    # a zero Kp leaves a leading zero in C(z)'s numerator (MIGO on osc-zeta0.1 is pure integral action),
    # which tf2ss would strip with a BadCoefficients warning: strip it here
    cn = np.trim_zeros(cn, "f") if np.any(cn) else np.zeros(1)
    ctrl = tuple(np.atleast_2d(m) for m in signal.tf2ss(cn, cd))
    return _feedback(_delayed(discrete_plant(p)), ctrl)


def frequency_grid(Ts):
    """The frequencies (Hz) at which ``loop_numbers`` evaluates the loop: log- and linearly spaced to Nyquist."""
    nyq = 0.5 / Ts
    return np.unique(np.concatenate([np.logspace(-5, math.log10(nyq), 40000), np.linspace(1e-5, nyq, 40000)]))


def loop_numbers(p, c) -> dict:
    """Closed-loop stability, Ms and the smallest |phase margin| of the classical design on the sampled plant.

    Parameters
    ----------
    p : dict
        A plant of ``PLANTS``.
    c : dict
        An error-driven PID (``pid_z``).

    Returns
    -------
    dict
        ``stable`` (the closed-loop matrix's eigenvalues inside the unit circle), ``ms`` (the largest
        |1/(1 + C G)| on ``frequency_grid``, refined between the grid's neighbours of the peak),
        ``pm`` (degrees: of the gain crossovers' phase margins, the smallest in magnitude; None without one)
        and ``kick`` (the first-sample voltage on a unit step, Kp + Kd/T). G is the state space's
        frequency response (``plant_response``), C(z) the PID's polynomials: the loop is their product
        per frequency, never a product polynomial.
    """
    Ts = p["Ts"]
    pd = discrete_plant(p)
    cn, cd = pid_z(c, Ts)
    stable = _stable(closed_loop(p, c)[0])
    f = frequency_grid(Ts)

    def L(x):
        z = np.exp(2j * np.pi * np.asarray(x, float) * Ts)
        out = np.polyval(cn, z) / np.polyval(cd, z) * plant_response(pd, x)
        return out if np.ndim(x) else out[0]

    S = np.abs(1.0 / (1.0 + L(f)))
    k = int(np.argmax(S))
    res = minimize_scalar(lambda x: -abs(1.0 / (1.0 + L(x))), bounds=(f[max(k - 1, 0)], f[min(k + 1, f.size - 1)]),
                          method="bounded", options={"xatol": 1e-12})
    ms = max(float(S[k]), float(-res.fun))
    lm = np.log(np.abs(L(f)))
    pms = []
    for i in np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))[0]:
        fc = brentq(lambda x: float(np.log(np.abs(L(x)))), f[i], f[i + 1], xtol=1e-14)
        pms.append(float(np.remainder(np.degrees(np.angle(L(fc))), 360.0) - 180.0))
    return dict(stable=stable, ms=ms, pm=min(pms, key=abs) if pms else None,
                kick=abs(c["Kp"] + (c["Kd"] / c["T"] if c["Kd"] else 0.0)))


# ---------------------------------------------------------------------------------------------
# writing

def _x(v: float) -> str:
    """A number as YAML text: positional, 10 significant digits, no exponent."""
    return np.format_float_positional(float(v), precision=10, unique=True, fractional=False, trim="-")


def _list(xs) -> str:
    return "[" + ", ".join(_x(v) for v in xs) + "]"


def _nice_up(x: float) -> float:
    """The smallest value of the 1-2-5 series (times a power of ten) that is at least x."""
    e = math.floor(math.log10(x))
    for m in (1, 2, 5, 10):
        if m * 10 ** e >= x * (1 - 1e-12):
            return float(m * 10 ** e)
    return float(10 ** (e + 1))


def plant_yaml(p) -> str:
    lines = [f"# {p['formula']}: {FAMILIES[p['family']]['title']} (benchmark batch; generated by "
             "benchmarks/batch/make_batch.py, do not edit)",
             f"name: {p['name']}",
             f"description: \"benchmark batch plant {p['formula']}, discretised (zoh)\"",
             "quantity: position",
             "input_unit: V",
             "output_unit: mm",
             f"sample_time: {_x(p['Ts'])}            # {p['ts_reason']}"]
    if p["open_loop"] != "stable":
        lines.append(f"open_loop: {p['open_loop']}")
    if p["delay"]:
        lines.append(f"input_delay: {_x(p['delay'])} s             # {int(round(p['delay'] / p['Ts']))} samples")
    lines += ["discretization: zoh",
              "published:",
              f"  ct_tf: {{num: {_list(p['num'])}, den: {_list(p['den'])}, source: \"{p['formula']}\"}}",
              "use: ct_tf",
              "use_reason: the continuous model is the definition of the benchmark plant",
              "provenance: \"Astrom and Hagglund's PID test batch (Advanced PID Control, ISA 2006, Sect. 7.2; "
              "IFAC PID'00 benchmark systems)\""]
    return "\n".join(lines) + "\n"


SOURCES = {
    "SIMC": "Skogestad, Simple analytic rules for model reduction and PID controller tuning, J. Process Control 13 "
            "(2003) 291-309",
    "AMIGO": "Astrom and Hagglund, Revisiting the Ziegler-Nichols step response method for PID control, J. Process "
             "Control 14 (2004) 635-650; Advanced PID Control (ISA 2006), Sect. 7.6",
    "MIGO": "Astrom, Panagopoulos and Hagglund, Design of PI controllers based on non-convex optimization, "
            "Automatica 34 (1998) 585-601",
}


def _wrap(text: str, indent: str) -> list[str]:
    return textwrap.wrap(text, width=116, initial_indent=indent, subsequent_indent=indent, break_on_hyphens=False)


def spec_yaml(p, c, ln, cl) -> str:
    """The spec of plant ``p``: its family's generic limits at its time scale, the classical design ``c`` to compare."""
    fam = FAMILIES[p["family"]]
    s, Ts = p["scale"], p["Ts"]
    at = 0.5 * s
    dur = at + fam["window"] * s
    settle = fam["settle"] * s
    U = _nice_up(1.5 * cl["u_peak"])
    ms_max = math.ceil(ln["ms"] * 1000.0) / 1000.0
    fmax = min(10.0, s)
    samples = int(math.floor(dur / Ts + 1e-9)) + 1
    ser = ""
    if c["series"] is not None and c["rule"].startswith("SIMC"):
        Kc, tI, tD = c["series"]
        ser = (f" Series form Kc = {Kc:.6g}, tau_I = {tI:.6g} s, tau_D = {tD:.6g} s; parallel Kp = Kc (1 + tau_D/tau_I), "
               "Ki = Kc/tau_I, Kd = Kc tau_D.")
    head = (f"{fam['title']} with {p['formula']}; the family's generic spec at this plant's time scale {s:g} s "
            f"({fam['scale']}): settling into 2 % within {fam['settle']:g} scales, the run {fam['window']:g} scales "
            f"after the step ({samples} samples at Ts = {Ts:g} s). Ms limit: the classical design's Ms "
            f"{ln['ms']:.6f} rounded up at the third decimal. Actuator +/-{U:g} V: 1.5 x the classical design's "
            f"largest voltage on the unit step ({cl['u_peak']:.4g} V) rounded up on the 1-2-5 series, so it never "
            "saturates.")
    note = (f"{c['what']}.{ser} Why this rule: {c['why']}. Derivative filter Tf = Td/{N_FILTER:g}; back-calculation "
            "tracking time sqrt(Ti Td) (PID), Ti (PI) or the time scale (I only). Verified error-driven (b = c = 1). make_batch.py's own "
            f"evaluation (scipy zoh, linear loop): Ms {ln['ms']:.4f}, phase margin {ln['pm']:.3g} deg, 2 % settling "
            f"{cl['settling']:.4g} s, overshoot {cl['overshoot']:.3g} %.")
    src = SOURCES[c["rule"].split()[0]]
    lines = [f"# Benchmark batch: {p['formula']}. Generated by benchmarks/batch/make_batch.py (do not edit).",
             "description: >-", *_wrap(head, "  "),
             f"plant: plants/{p['name']}.yaml",
             "controller:",
             "  family: pid",
             f"  derivative_filter: {{min: {_x(Ts)} s, max: {_x(fmax)} s}}",
             "  setpoint_weights: {b: [0, 1], c: 0}",
             f"  engine: {ENGINE}      # whole runs in the global phase, three independent runs (make_batch.py)",
             f"actuator: {{min: -{_x(U)} V, max: {_x(U)} V}}",
             "requirements:",
             f"  overshoot_max: {fam['overshoot']} %",
             f"  settling_time_max: {_x(settle)} s",
             "  settling_band: 2 %",
             "  zero_steady_state_error: true",
             f"  phase_margin_min: {fam['pm']} deg",
             f"  peak_sensitivity_max: {_x(ms_max)}",
             "scenarios:",
             f"  - {{name: unit-step, duration: {_x(dur)} s, reference: [{{at: {_x(at)} s, value: 1 mm}}]}}",
             "objective: fastest_settling",
             "compare_with:",
             f"  name: \"{c['rule']}\"",
             f"  source: \"{src}\"",
             f"  pid: {{form: zoh, Kp: {_x(c['Kp'])}, Ki: {_x(c['Ki'])}, Kd: {_x(c['Kd'])}, T: {_x(c['T'])} s, "
             f"Ka: {_x(c['Ka'])}}}",
             "  note: >-", *_wrap(note, "    ")]
    return "\n".join(lines) + "\n"


def classical_numbers(p, c) -> dict:
    """The classical design's linear unit-step response over the spec's run: largest voltage, settling, overshoot."""
    fam = FAMILIES[p["family"]]
    t, y, u = step_response(p, c, fam["window"] * p["scale"])
    return dict(u_peak=float(np.max(np.abs(u))), settling=settling(t, y), overshoot=max(0.0, 100 * (y.max() - 1.0)))


def build() -> dict[Path, str]:
    out = {}
    for p in PLANTS:
        c = classical(p)
        ln = loop_numbers(p, c)
        if not ln["stable"]:
            raise SystemExit(f"{p['name']}: the classical design ({c['rule']}) does not stabilise the sampled plant")
        out[HERE / "plants" / f"{p['name']}.yaml"] = plant_yaml(p)
        out[HERE / f"{p['name']}-pid.yaml"] = spec_yaml(p, c, ln, classical_numbers(p, c))
    return out


# ---------------------------------------------------------------------------------------------
# --check: the committed files against the generated ones, by content

# A number printed with k significant digits may differ by this many units in its last printed digit
# (of the coarser of the two printings), plus this much relative: the two sides may round a nearly
# equal value differently (another CPU's BLAS/LAPACK changes the last bits of Ms, a phase margin or a
# settling time), and 1e-9 covers the binary representation of the decimal difference.
NUMBER_TOLERANCE = (1.0, 1e-9)
# a number inside a text: a minus sign belongs to it unless it joins words or numbers ("1-2-5", "291-309")
_NUMBER = re.compile(r"(?:(?<![\w)])-)?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def _unit(printed: str) -> float:
    """One unit in the last digit of a printed number ("1.5284" -> 1e-4, "43" -> 1, "1e-05" -> 1e-5)."""
    mant, _, exp = printed.lower().partition("e")
    return 10.0 ** ((int(exp) if exp else 0) - len(mant.partition(".")[2]))


def _numbers_agree(a: str, b: str) -> bool:
    """Two printed numbers within ``NUMBER_TOLERANCE``."""
    units, rel = NUMBER_TOLERANCE
    x, y = float(a), float(b)
    return abs(x - y) <= units * max(_unit(a), _unit(b)) + rel * max(abs(x), abs(y))


def _text_difference(old: str, new: str) -> str | None:
    """The first difference of two texts: their words exactly, the numbers in them within the tolerance."""
    words_o, words_n = _NUMBER.split(old), _NUMBER.split(new)
    nums_o, nums_n = _NUMBER.findall(old), _NUMBER.findall(new)
    for k in range(max(len(words_o), len(words_n))):
        a = words_o[k] if k < len(words_o) else ""
        b = words_n[k] if k < len(words_n) else ""
        if a != b or (k < len(words_o)) != (k < len(words_n)):
            at = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
            return f"text {a[max(at - 30, 0):at + 30]!r} vs {b[max(at - 30, 0):at + 30]!r}"
        if k < len(nums_o) and k < len(nums_n) and not _numbers_agree(nums_o[k], nums_n[k]):
            return f"number {nums_o[k]} vs {nums_n[k]}" + (f" (after {a[-30:]!r})" if a.strip() else "")
    return None


def _value_difference(old, new, where: str) -> str | None:
    """The first difference of two parsed YAML values, ``where`` naming the place (keys and indices)."""
    here = where or "(top)"

    def number(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if number(old) and number(new):
        # a YAML number keeps its printed digits: repr of a float read from at most 15 digits gives them back
        return None if _numbers_agree(repr(old), repr(new)) else f"{here}: {old!r} vs {new!r}"
    if isinstance(old, str) and isinstance(new, str):
        d = _text_difference(old, new)
        return None if d is None else f"{here}: {d}"
    if isinstance(old, dict) and isinstance(new, dict):
        if set(old) != set(new):
            return (f"{here}: keys only in the committed file {sorted(set(old) - set(new), key=str)}, only in the "
                    f"generated one {sorted(set(new) - set(old), key=str)}")
        for k in new:
            d = _value_difference(old[k], new[k], f"{where}.{k}" if where else str(k))
            if d is not None:
                return d
        return None
    if isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            return f"{here}: {len(old)} items vs {len(new)}"
        for i, (a, b) in enumerate(zip(old, new)):
            d = _value_difference(a, b, f"{where}[{i}]")
            if d is not None:
                return d
        return None
    return None if type(old) is type(new) and old == new else f"{here}: {old!r} vs {new!r}"


def _comments(yaml, text: str) -> list[str]:
    """The comments of a YAML text, in order: what no token of the scanner covers (parsing drops them)."""
    covered = np.zeros(len(text) + 1, bool)
    for tok in yaml.scan(text):
        covered[tok.start_mark.index:tok.end_mark.index] = True
    rest = "".join(ch if not covered[i] else "\n" for i, ch in enumerate(text))
    return [m.group(0).rstrip() for m in re.finditer(r"#[^\n]*", rest)]


def file_difference(old: str, new: str) -> str | None:
    """The first difference in content of a committed YAML file ``old`` and the generated ``new``.

    Parameters
    ----------
    old, new : str
        The two YAML texts.

    Returns
    -------
    str or None
        None when both parse to the same structure, with the same keys, strings, booleans and
        comments except for numbers, and every number (a YAML number, or one inside a string or a
        comment) within ``NUMBER_TOLERANCE``; else the first difference: where (the keys, or
        ``comments``) and both values, the committed one first. Line breaks of folded text do not
        count: a number printed with one digit more or less re-wraps a description.
    """
    from ruamel.yaml import YAML  # synth's YAML library; imported here: only --check needs it
    from ruamel.yaml.error import YAMLError
    yaml = YAML(typ="safe", pure=True)
    try:
        parsed = [yaml.load(t) for t in (old, new)]
        comments = [_comments(yaml, t) for t in (old, new)]
    except YAMLError as e:
        return f"not YAML: {str(e).splitlines()[0]}"
    return _value_difference(parsed[0], parsed[1], "") or _value_difference(comments[0], comments[1], "comments")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    files = build()
    if "--check" in argv:
        bad = 0
        for f, text in files.items():
            diff = file_difference(f.read_text(), text) if f.is_file() else "missing"
            if diff is not None:
                bad += 1
                print(f"differs: {f}: {diff}" + ("" if diff == "missing" else " (committed vs generated)"))
        return 1 if bad else 0
    (HERE / "plants").mkdir(exist_ok=True)
    for f, text in files.items():
        f.write_text(text)
    print(f"wrote {len(files)} files under {HERE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
