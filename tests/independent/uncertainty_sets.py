"""Independent checks of uncertainty sets the checker hooks in: rounding members of a pole/zero table, and the
gain interval of a gain set.  Nothing here imports ``synth``.

Rounding on a plant that ``use:``s its ``zpk`` form (README: rounding acts on the digits of the form the
plant file uses): the printed numbers are, in order, every zero then every pole as listed (a real root one
number; a complex root its real then its imaginary part, the conjugate listed after it no number of its own
but the conjugate of the perturbed root), then the gain.  Member i of the verification stream (design
stream: ``d<i>``) is numpy's default generator on ``SeedSequence(seed, spawn_key=(0,))`` (design:
``(1,)``), one ``uniform(-1, 1, P)`` vector per member in member order, P the count of printed numbers;
each number moves by its entry times half a unit of its ``digits``-th significant digit.  The member is
rebuilt here from the plant file and compared with the certificate's num/den.

Gain interval (README: ``gain_interval`` of a ``perturb: gain`` set): the open interval (low, high) of
plant-gain factors k containing 1 over which den_C den_G + k num_C num_G has every root inside the unit
circle.  Re-derived here by scanning k geometrically from 1 outwards (steps of 1 %) until a root is on
or outside the circle, then bisecting on the largest root modulus (the roots as eigenvalues of the loop's
state matrix, C and G each in observable canonical form: see ``_closed_loop``); no boundary within a factor of 1e6 of
1 counts as none (0 below, inf above).  Each end's frequency is the angle of the closed-loop root nearest
the unit circle at that end.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["printed_zpk", "zpk_rounding_member", "zpk_rounding_problem", "stable_gain_interval",
           "check_gain_interval"]

MEMBER_RTOL = 1e-9        # a rebuilt member's coefficients vs the certificate's (max |diff| / max |coef|)
SCAN_STEP = 1.01          # geometric step of the scan for an end
SCAN_FAR = 1e6            # no end within this factor of 1: none
END_RTOL = 1e-6           # the certificate's ends vs the bisection's
END_HZ_TOL = 1e-5         # an end's frequency, as a fraction of the Nyquist frequency


def _cplx(s) -> complex:
    return complex(str(s).replace(" ", "").replace("i", "j"))


def printed_zpk(doc: dict, table: bool = False) -> tuple | None:
    """(zeros, poles, gain) of a plant file's ``published.zpk`` when the file uses it (or, with ``table``, prints
    it: a set's ``form: zpk``), else None."""
    if doc.get("use") != "zpk" and not (table and (doc.get("published") or {}).get("zpk")):
        return None
    f = (doc.get("published") or {}).get("zpk") or {}
    return [_cplx(z) for z in f.get("zeros") or []], [_cplx(p) for p in f.get("poles") or []], float(f["gain"])


def _half_unit(x: float, digits: int) -> float:
    return 0.5 * 10.0 ** (math.floor(math.log10(abs(x))) - digits + 1) if x != 0 else 0.0


def zpk_rounding_member(zpk: tuple, digits: int, seed: int, index: int, design: bool) -> tuple:
    """num, den (monic) of rounding member ``index`` of a pole/zero table (see the module docstring)."""
    zeros, poles, gain = zpk
    # the printed numbers: (list name, position, part) in draw order; conjugates recorded to follow their partner
    slots, conj = [], []
    for which, roots in (("z", zeros), ("p", poles)):
        taken = set()
        for i, r in enumerate(roots):
            if i in taken:
                continue
            slots.append((which, i, "re", r.real))
            if r.imag != 0:
                slots.append((which, i, "im", r.imag))
                for j in range(i + 1, len(roots)):
                    if j not in taken and roots[j] == r.conjugate():
                        taken.add(j)
                        conj.append((which, j, i))
                        break
    slots.append(("k", 0, "re", gain))
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(1 if design else 0,)))
    for _ in range(index):
        rng.uniform(-1, 1, len(slots))
    u = rng.uniform(-1, 1, len(slots))
    out = {"z": [0j] * len(zeros), "p": [0j] * len(poles), "k": [0j]}
    for (which, i, part, x), ui in zip(slots, u):
        v = x + ui * _half_unit(x, digits)
        out[which][i] += v if part == "re" else 1j * v
    for which, j, i in conj:
        out[which][j] = out[which][i].conjugate()
    k = out["k"][0].real
    num = np.array([k])
    for z in out["z"]:
        num = np.convolve(num, [1.0, -z])
    den = np.array([1.0 + 0j])
    for p in out["p"]:
        den = np.convolve(den, [1.0, -p])
    return np.real(num), np.real(den)


def zpk_rounding_problem(doc: dict, digits: int, seed: int, index: int, design: bool, num, den,
                         table: bool = False) -> str | None:
    """Why the certificate's num/den is not rounding member ``index`` of the plant file's pole/zero table, or None.

    ``table``: the set names ``form: zpk``, so the table is rounded even when the file uses its tf form.
    """
    zpk = printed_zpk(doc, table)
    if zpk is None:
        return "the plant file prints no pole/zero table to round" if table else None
    en, ed = zpk_rounding_member(zpk, digits, seed, index, design)
    a_n, a_d = np.asarray(num, float), np.asarray(den, float)
    a_n, a_d = a_n / a_d[0], a_d / a_d[0]
    a_n = np.trim_zeros(a_n, "f")
    # an input dead time (the file's, or the spec's computation delay) is z^-N: N trailing zeros of den, checked
    # with the base plant; the table has no pole at 0, so the rebuilt den has none
    a_d = np.trim_zeros(a_d, "b")
    for what, a, b in (("num", a_n, en), ("den", a_d, ed)):
        if len(a) != len(b):
            return f"{what} has {len(a)} coefficients, the rebuilt rounding member {len(b)}"
        d = float(np.max(np.abs(a - b))) / max(float(np.max(np.abs(b))), 1e-300)
        if d > MEMBER_RTOL:
            return (f"{what} {a.tolist()} is not the rounding member rebuilt from the printed poles, zeros and gain "
                    f"{b.tolist()} (max |diff| / max |coef| = {d:.3g} > {MEMBER_RTOL:g})")
    return None


def _observable(num, den) -> tuple:
    """(A, B, C, D) of the proper num/den (descending powers of z) in observable canonical form."""
    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    num, den = (num if num.size else np.zeros(1)) / den[0], den / den[0]
    n = den.size - 1
    num = np.concatenate([np.zeros(n + 1 - num.size), num])
    d = float(num[0])
    A = np.zeros((n, n))
    if n:
        A[:, 0] = -den[1:]
        A[:-1, 1:] = np.eye(n - 1)
    C = np.zeros(n)
    if n:
        C[0] = 1.0
    return A, num[1:] - d * den[1:], C, d


def _loop(numC, denC, numG, denG) -> tuple:
    """Realisations of C (the feedback path, u = -C y) and G, each on its own."""
    return _observable(numC, denC), _observable(numG, denG)


def _closed_loop(lp, k: float) -> np.ndarray:
    """State matrix of the loop with the plant times k: x' = Ag x + Bg u, y = k (Cg x + Dg u), xc' = Ac xc - Bc y,
    u = Cc xc - Dc y. Its eigenvalues are the closed-loop poles; factor by factor the realisations keep the
    conditioning the expanded den_C den_G + k num_C num_G loses near z = 1 (5e-5 of root modulus for a PID's
    integrator beside the slow poles of ipmc1-force)."""
    (Ac, Bc, Cc, Dc), (Ag, Bg, Cg, Dg) = lp
    n, m = Ag.shape[0], Ac.shape[0]
    s = 1.0 / (1.0 + k * Dc * Dg)          # u = s (Cc xc - k Dc Cg x)
    Ux, Uc = -s * k * Dc * Cg, s * Cc
    Yx, Yc = k * Cg + k * Dg * Ux, k * Dg * Uc
    M = np.zeros((n + m, n + m))
    M[:n, :n] = Ag + np.outer(Bg, Ux)
    M[:n, n:] = np.outer(Bg, Uc)
    M[n:, :n] = -np.outer(Bc, Yx)
    M[n:, n:] = Ac - np.outer(Bc, Yc)
    return M


def _roots(lp, k):
    M = _closed_loop(lp, k)
    return np.linalg.eigvals(M) if M.size else np.zeros(0, complex)


def _rho(lp, k) -> float:
    r = _roots(lp, k)
    return float(np.max(np.abs(r))) if r.size else 0.0


def _end(lp, step: float) -> float:
    """The first factor from 1 outwards (times ``step`` each time) with a root on or outside the circle, bisected."""
    inside, k = 1.0, 1.0
    while True:
        nxt = k * step
        if nxt > SCAN_FAR or nxt < 1.0 / SCAN_FAR:
            return math.inf if step > 1 else 0.0
        if _rho(lp, nxt) >= 1.0:
            outside = nxt
            break
        inside = k = nxt
    for _ in range(200):
        mid = math.sqrt(inside * outside)
        if _rho(lp, mid) < 1.0:
            inside = mid
        else:
            outside = mid
        if abs(outside - inside) <= 1e-14 * outside:
            break
    return outside


def stable_gain_interval(numC, denC, numG, denG) -> tuple | None:
    """(low, high) of the factors k around 1 for which the loop with the plant times k is stable, or None."""
    lp = _loop(numC, denC, numG, denG)
    if not _rho(lp, 1.0) < 1.0:
        return None
    return _end(lp, 1.0 / SCAN_STEP), _end(lp, SCAN_STEP)


def _end_hz(lp, k: float, Ts: float) -> float:
    r = _roots(lp, k)
    z = r[int(np.argmin(np.abs(np.abs(r) - 1.0)))]
    return abs(float(np.angle(z))) / (2 * math.pi * Ts)


def check_gain_interval(cx, where: str, gi: dict, c: dict, base, amount: float, number) -> None:
    """The ``gain_interval`` of a gain set against the one re-derived here (module docstring).

    ``cx`` is the checker's context (``close``, ``equal``, ``problem``), ``c`` the certificate's controller
    (its feedback-path ``num``/``den``), ``base`` the set's plant model (``num``, ``den``, ``Ts``), ``amount``
    the set's half-width as a fraction, ``number`` the checker's reader of certificate numbers.
    """
    if base is None or c.get("num") is None:
        return
    w = f"{where} gain_interval"
    mine = stable_gain_interval(c["num"], c["den"], base.num, base.den)
    lo_s, hi_s = 1.0 - amount, 1.0 + amount
    cx.close(w, "set_range[0]", lo_s, (gi.get("set_range") or [None, None])[0], rtol=1e-12, atol=0)
    cx.close(w, "set_range[1]", hi_s, (gi.get("set_range") or [None, None])[1], rtol=1e-12, atol=0)
    if mine is None:
        cx.equal(w, "low (the loop is unstable at factor 1: no interval)", None, gi.get("low"))
        cx.equal(w, "set_range_proven_stable", False, gi.get("set_range_proven_stable"))
        return
    lo, hi = mine
    lp = _loop(c["num"], c["den"], base.num, base.den)
    for name, k in (("low", lo), ("high", hi)):
        theirs = number(gi.get(name))
        if k in (0.0, math.inf) or theirs in (0.0, math.inf):
            # no end found within a factor of 1e6: the certificate's must be none or beyond that too
            if not (k == theirs or (k == 0.0 and theirs < 1.0 / SCAN_FAR) or (k == math.inf and theirs > SCAN_FAR)):
                cx.fail(w, name, k, theirs, "an end of the stable interval (bisection on max |root|)")
            continue
        cx.close(w, name, k, theirs, rtol=END_RTOL, atol=0, note="bisection on max |closed-loop pole|")
        hz = gi.get(f"{name}_hz")
        if hz is not None:
            cx.close(w, f"{name}_hz", _end_hz(lp, k, base.Ts), number(hz), rtol=0, atol=END_HZ_TOL * 0.5 / base.Ts,
                     note="angle of the closed-loop root on the unit circle at that end")
    cx.equal(w, "set_range_proven_stable", bool(lo < lo_s and hi_s < hi), gi.get("set_range_proven_stable"))
