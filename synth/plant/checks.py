"""Consistency checks across a plant's published forms.

Each check returns findings (info / warning / error) rather than raising: the
published data is what it is, and the engineer needs to see where it disagrees.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from .model import Finding, Plant

__all__ = ["run_checks", "match_roots", "interval_members"]

STABILITY_TOL = 1e-9


def match_roots(a, b) -> float:
    """Largest distance between two root sets after optimal one-to-one matching (inf if sizes differ)."""
    a = np.asarray(a, complex)
    b = np.asarray(b, complex)
    if len(a) != len(b):
        return float("inf")
    if len(a) == 0:
        return 0.0
    cost = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(cost)
    return float(cost[r, c].max())


def _dc(G) -> float:
    return G.dcgain()


def interval_members(num_boxes, den_boxes, n: int, seed, rng=None):
    """Draw ``n`` coefficient vectors uniformly and independently from the boxes (seeded, or from ``rng``)."""
    rng = np.random.default_rng(seed) if rng is None else rng
    nb = np.asarray(num_boxes, float)
    db = np.asarray(den_boxes, float)
    num = rng.uniform(nb[:, 0], nb[:, 1], size=(n, len(nb)))
    den = rng.uniform(db[:, 0], db[:, 1], size=(n, len(db)))
    return num, den


def run_checks(plant: Plant) -> list[Finding]:
    """Run every consistency check on ``plant`` and return the findings."""
    out: list[Finding] = []
    lo, hi = plant.band_hz if plant.band_hz is not None else (None, None)
    for name, G in plant.forms.items():
        out.extend(_stability(plant, name, G))
        dc = _dc(G)
        out.append(Finding(f"dc_gain[{name}]", "info",
                           f"{'used' if name == plant.form_used else 'alternative'} form {name!r}: DC gain {dc:.4g} "
                           f"{plant.output_unit}/{plant.input_unit}" + (" (a pole at z = 1)" if not np.isfinite(dc) else ""),
                           dc))
    used = plant.forms[plant.form_used]
    for name, G in plant.forms.items():
        if name == plant.form_used:
            continue
        dp = match_roots(used.poles(), G.poles())
        dz = match_roots(used.zeros(), G.zeros())
        sev = "info" if dp < 5e-4 else "warning"
        out.append(Finding(f"pole_mismatch[{plant.form_used}~{name}]", sev,
                           f"poles of {plant.form_used!r} and {name!r} differ by at most {dp:.4g}"
                           if np.isfinite(dp) else f"{plant.form_used!r} and {name!r} have different orders", dp))
        out.append(Finding(f"zero_mismatch[{plant.form_used}~{name}]", "info" if dz < 5e-4 else "warning",
                           f"zeros of {plant.form_used!r} and {name!r} differ by at most {dz:.4g}"
                           if np.isfinite(dz) else f"{plant.form_used!r} and {name!r} have different numbers of zeros", dz))
        d1, d2 = _dc(used), _dc(G)
        ratio = d2 / d1 if d1 != 0 else float("inf")
        if not np.isfinite(ratio):  # one form integrates (a pole at z = 1): there is no finite ratio to print
            text = f"DC gain of {name!r} is {d2:.4g}, that of {plant.form_used!r} {d1:.4g}: no finite ratio"
        else:
            text = f"DC gain of {name!r} is {ratio:.4g} times that of {plant.form_used!r}"
        out.append(Finding(f"dc_gain_ratio[{name}/{plant.form_used}]",
                           "info" if np.isfinite(ratio) and abs(np.log10(abs(ratio))) < 0.02 else "warning", text,
                           ratio))
        if lo is None:
            continue  # no identified band stated: nothing to compare inside it
        f = np.logspace(np.log10(max(lo, 1e-4)), np.log10(hi), 200)
        z = np.exp(2j * np.pi * f * plant.Ts)
        with np.errstate(all="ignore"):
            m1 = np.abs(used(z))
            m2 = np.abs(G(z))
            ddb = float(np.max(np.abs(20 * np.log10(m2 / m1))))
        out.append(Finding(f"band_mismatch[{plant.form_used}~{name}]", "info" if ddb < 0.5 else "warning",
                           f"inside the identified band {lo:g}-{hi:g} Hz the magnitudes of {plant.form_used!r} and "
                           f"{name!r} differ by up to {ddb:.3g} dB", ddb))
    if plant.has_feedthrough:
        d = plant.num[0] / plant.den[0]
        out.append(Finding("feedthrough", "info",
                           f"direct feedthrough D = {d:.4g}: the closed loop with a non-strictly-proper controller is algebraic", d))
    nyq = 0.5 / plant.Ts
    outside = []
    for p in used.poles() if hi is not None else ():
        if abs(p) > 0 and abs(np.angle(p)) > 1e-9:
            fp = abs(np.angle(p)) / (2 * np.pi * plant.Ts)
            if fp > hi:
                outside.append(fp)
    if outside:
        out.append(Finding("modes_outside_band", "info",
                           f"oscillatory poles at {', '.join(f'{x:.1f}' for x in sorted(set(np.round(outside, 1))))} Hz lie "
                           f"outside the identified band (up to {hi:g} Hz; Nyquist {nyq:g} Hz)", max(outside)))
    if plant.interval is not None:
        out.extend(_interval_checks(plant))
    return out


def _stability(plant: Plant, name: str, G) -> list[Finding]:
    """Poles on and outside the unit circle, judged against what the plant file declares (``open_loop``).

    Undeclared, a pole outside the circle (or at z = 1) in the used form is an error: in
    published data it usually means a misprinted coefficient. Declared ``integrating``, poles
    at z = 1 are information; declared ``unstable``, poles outside are too. A declaration the
    model does not bear out (integrating without a pole at 1, unstable without a pole
    outside) is an error as well.
    """
    tag = "used" if name == plant.form_used else "alternative"
    bad = "error" if name == plant.form_used else "warning"
    poles = np.asarray(G.poles(), complex)
    r = np.abs(poles)
    rmax = float(r.max()) if r.size else 0.0
    at_one = poles[np.abs(poles - 1.0) <= 1e-6]
    outside = poles[(r >= 1 + STABILITY_TOL) & (np.abs(poles - 1.0) > 1e-6)]
    on_circle = poles[(np.abs(r - 1) < 1e-4) & (np.abs(poles - 1.0) > 1e-6)]
    fmt = ", ".join
    listing = lambda ps: fmt(f"{p.real:.6g}{p.imag:+.4g}j (|z| = {abs(p):.6f})" for p in ps)  # noqa: E731
    decl = plant.open_loop
    used = name == plant.form_used
    hint = lambda what: f"; declare 'open_loop: {what}' in the plant file if the model is meant to be" if used else ""  # noqa: E731
    out = []
    if outside.size and decl != "unstable":
        out.append(Finding(f"stability[{name}]", bad, f"{tag} form {name!r} is unstable: pole(s) {listing(outside)}"
                           + hint("unstable"), rmax))
    elif at_one.size and decl == "stable":
        out.append(Finding(f"stability[{name}]", bad, f"{tag} form {name!r} has {at_one.size} pole(s) at z = 1 "
                           "(an integrator)" + hint("integrating"), rmax))
    elif decl == "integrating" and not at_one.size:
        out.append(Finding(f"stability[{name}]", bad, f"{tag} form {name!r} is declared integrating but has no pole "
                           f"at z = 1 (largest |pole| {rmax:.6f})", rmax))
    elif decl == "unstable" and not outside.size:
        out.append(Finding(f"stability[{name}]", bad, f"{tag} form {name!r} is declared unstable but has no pole "
                           f"outside the unit circle (largest |pole| {rmax:.6f})", rmax))
    elif decl != "stable":
        parts = ([f"{at_one.size} pole(s) at z = 1"] if at_one.size else []) + (
            [f"pole(s) outside the unit circle: {listing(outside)}"] if outside.size else [])
        out.append(Finding(f"stability[{name}]", "info", f"{tag} form {name!r} is {decl} as declared: "
                           + "; ".join(parts), rmax))
    else:
        out.append(Finding(f"stability[{name}]", "info", f"{tag} form {name!r} is stable (max |pole| = {rmax:.4f})",
                           rmax))
    if on_circle.size:
        out.append(Finding(f"near_unit_circle[{name}]", "warning", f"{tag} form {name!r} has pole(s) on or next to "
                           f"the unit circle: {listing(on_circle)}", float(np.abs(on_circle).max())))
    return out


def _interval_checks(plant: Plant, n: int = 4000, seed: int = 0) -> list[Finding]:
    num_b, den_b = plant.interval[0], plant.interval[1]
    num, den = interval_members(num_b, den_b, n, seed)
    dc = num[:, -1] / den[:, -1]
    unstable = 0
    for d in den:
        if np.max(np.real(np.roots(d))) >= 0:
            unstable += 1
    frac = unstable / n
    return [
        Finding("interval_dc_gain", "info",
                f"{n} members drawn uniformly from the coefficient boxes (seed {seed}): DC gain from "
                f"{dc.min():.3g} to {dc.max():.3g} {plant.output_unit}/V (median {np.median(dc):.3g})", float(dc.max() / dc.min())),
        Finding("interval_stability", "warning" if unstable else "info",
                f"{unstable} of {n} members ({100 * frac:.2f} %) are unstable", frac),
    ]
