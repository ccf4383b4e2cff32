"""Closed-loop peaks re-derived for the independent checker: Mt, the balanced disk margin, the noise gain, max |W T|.

Nothing here imports ``synth`` (nor the checker: it calls back only through the ``cx`` object it is
given). Definitions (README, "Requirements, by definition"), with L = C G, C the certificate's
``num``/``den`` (the feedback path), G the plant, on (0, Nyquist]:

* ``complementary_peak``: Mt = max |T|, T = L / (1 + L);
* ``disk_margin``: the balanced (skew 0) disk margin alpha = 1 / max |(S - T) / 2|, S = 1 / (1 + L),
  reported as its phase margin 2 atan(alpha / 2) in deg and its gain range
  [20 log10((1 - alpha/2) / (1 + alpha/2)), 20 log10((1 + alpha/2) / (1 - alpha/2))] dB (the upper end
  +inf, the lower -inf, when alpha >= 2);
* ``noise_gain``: max |C S| (V per output unit);
* ``unmodelled_dynamics``: max |W T| with |W(f)| = in_band up to the top f_b of the plant's identified
  band, beyond from ``from`` x f_b, log |W| linear in log f between; met when < 1 (strict).

Each function is formed from C(z) and G(z), each evaluated as the ratio of its own polynomials at
z = exp(j 2 pi f Ts) (z = -1 exactly at Nyquist; not the expanded products, which near z = 1 lose the
product of the two conditions), on a grid of its own: 20000 log-spaced and 20000
linear points to Nyquist, thickened (1001 points over +/- 25 bandwidths) around every root of the
loop's and the closed loop's polynomials within 0.3 of the unit circle and at the weight's two
corners; the 12 largest local maxima are refined by bounded scalar maximisation (scipy, xatol 1e-12 Hz).
"""
from __future__ import annotations

import math

import numpy as np

# spec keys -> the unit the checker's read_spec converts them to (None: kept as written)
SPEC_KEYS = {"complementary_peak_max": "1", "disk_margin_min": "deg", "noise_gain_max": "1",
             "unmodelled_dynamics": None}
# requirement name -> (spec key, kind)
LOOP_REQ_KEYS = {"complementary_peak": ("complementary_peak_max", "max"), "disk_margin": ("disk_margin_min", "min"),
                 "noise_gain": ("noise_gain_max", "max"), "unmodelled_dynamics": ("unmodelled_dynamics", "max")}
# the frequency-section fields compared when a certificate has them: values, and where they bind (Hz)
VALUE_KEYS = ("complementary_peak", "disk_margin_alpha", "disk_margin_deg", "noise_gain", "unmodelled_dynamics_peak")
HZ_KEYS = ("complementary_peak_hz", "disk_margin_hz", "noise_gain_hz", "unmodelled_dynamics_hz")
REFINE = 12
_CACHE: dict = {}


def _percent(v) -> float:
    """A weight level as a fraction: written with its % sign (a bare number is refused, as the README says)."""
    s = str(v).strip()
    if isinstance(v, (int, float)) or not s.endswith("%"):
        raise ValueError(f"unmodelled_dynamics level {v!r} is not written as a percentage")
    return float(s[:-1]) / 100.0


def weight_of(spec_value) -> tuple:
    """(in_band, beyond, from) of a spec's ``unmodelled_dynamics`` mapping, levels as fractions."""
    return _percent(spec_value["in_band"]), _percent(spec_value["beyond"]), float(spec_value["from"])


def weight_magnitude(f, weight, band_top_hz: float) -> np.ndarray:
    """|W(f)|, dimensionless, for ``weight`` = (in_band, beyond, from) and the band's top (Hz)."""
    lo, hi, fac = weight
    f = np.asarray(f, float)
    out = np.empty(f.shape)
    f1, f2 = band_top_hz, fac * band_top_hz
    below, above = f <= f1, f >= f2
    mid = ~below & ~above
    out[below], out[above] = lo, hi
    s = (np.log10(f[mid]) - math.log10(f1)) / (math.log10(f2) - math.log10(f1))
    out[mid] = 10.0 ** (math.log10(lo) + s * (math.log10(hi) - math.log10(lo)))
    return out


def _padd(a, b) -> np.ndarray:
    n = max(len(a), len(b))
    out = np.zeros(n)
    out[n - len(a):] += a
    out[n - len(b):] += b
    return out


def _grid(Ts: float, polys, extra=()) -> np.ndarray:
    nyq = 0.5 / Ts
    parts = [np.logspace(-6, math.log10(nyq), 20000), np.linspace(nyq / 20000, nyq, 20000), [nyq], list(extra)]
    for p in polys:
        p = np.trim_zeros(np.asarray(p, float), "f")
        for root in (np.roots(p) if p.size > 1 else []):
            if root == 0 or not np.isfinite(root) or abs(1.0 - abs(root)) >= 0.3:
                continue
            fr = abs(np.angle(root)) / (2 * math.pi * Ts)
            bw = max(abs(1.0 - abs(root)) / (2 * math.pi * Ts), 1e-6)
            parts.append(fr + bw * np.linspace(-25, 25, 1001))
    f = np.unique(np.concatenate([np.asarray(x, float) for x in parts]))
    return f[(f >= 1e-6) & (f <= nyq)]


def _maximum(fun, f) -> tuple:
    """max of fun over the grid f, its largest local maxima refined; (value, Hz)."""
    from scipy.optimize import minimize_scalar
    v = fun(f)
    v = np.where(np.isnan(v), np.inf, v)
    k = int(np.argmax(v))
    best, at = float(v[k]), float(f[k])
    if not math.isfinite(best):
        return best, at
    left = np.concatenate([[True], v[1:] >= v[:-1]])
    right = np.concatenate([v[:-1] >= v[1:], [True]])
    idx = np.flatnonzero(left & right)
    # grid maxima below 99 % of the best cannot overtake it: the grid is 0.1 % apart in frequency and resolves
    # every lightly damped pole with 1001 points over +/-25 bandwidths (``_grid``), so refining raises a grid
    # maximum by far less than 1 %
    idx = idx[v[idx] >= 0.99 * best]
    for i in idx[np.argsort(-v[idx], kind="stable")][:REFINE]:
        lo, hi = f[max(i - 1, 0)], f[min(i + 1, f.size - 1)]
        if hi > lo:
            o = minimize_scalar(lambda x: -float(fun(np.array([x]))[0]), bounds=(lo, hi), method="bounded",
                                options={"xatol": 1e-12})
            if -o.fun > best:
                best, at = float(-o.fun), float(o.x)
    return best, at


def peaks(plant_num, plant_den, c_num, c_den, Ts: float, band_top_hz: float | None = None, weight=None,
          only: tuple | None = None) -> dict:
    """Every closed-loop peak of the loop (see the module docstring).

    Parameters
    ----------
    plant_num, plant_den, c_num, c_den : array_like
        G and C (feedback path), descending powers of z.
    Ts : float
        Sample time, s.
    band_top_hz : float, optional
        Top of the plant's identified band, Hz (for the weight).
    weight : tuple of float, optional
        (in_band, beyond, from) of ``unmodelled_dynamics``, levels as fractions.
    only : tuple of str, optional
        Compute only these maxima (``complementary_peak``, ``disk_margin``, ``noise_gain``,
        ``unmodelled_dynamics``): a Monte-Carlo member's requirements need just the spec's.

    Returns
    -------
    dict
        ``complementary_peak`` (+ ``_hz``), ``disk_margin_alpha``, ``disk_margin_deg``, ``disk_margin_gain_db``
        [lo, hi], ``disk_margin_hz``, ``noise_gain`` (+ ``_hz``); with a weight ``unmodelled_dynamics_peak``
        and ``unmodelled_dynamics_hz``; ``functions``: name -> the magnitude maximised (|T|, |(S - T)/2|,
        |C S|, |W T|) as a function of frequency (Hz).
    """
    key = (tuple(map(float, plant_num)), tuple(map(float, plant_den)), tuple(map(float, c_num)),
           tuple(map(float, c_den)), float(Ts), band_top_hz, weight, only)
    if key in _CACHE:
        return dict(_CACHE[key])
    nG, dG, nC, dC = (np.asarray(x, float) for x in (plant_num, plant_den, c_num, c_den))
    numL, denL = np.convolve(nC, nG), np.convolve(dC, dG)
    char = _padd(denL, numL)
    nyq = 0.5 / Ts
    corners = [] if weight is None else [x for x in (band_top_hz, weight[2] * band_top_hz) if 0 < x <= nyq]
    f = _grid(Ts, (numL, denL, char), corners)

    # C and G evaluated each on its own: the expanded numL / (denL + numL) is conditioned like the product of
    # their conditions near z = 1 (ipmc1-force's loops lose ~4e-8 of |T| in double that way, ~1e-11 factor by factor)
    coef = [list(map(float, p)) for p in (nC, dC, nG, dG)]

    def horner(c, z):  # one point: plain Python is ~10x quicker than np.polyval on a 1-element array
        acc = 0j
        for a in c:
            acc = acc * z + a
        return acc

    def cg(x):
        if x.size == 1:  # the refinement's single points (minimize_scalar)
            z = -1.0 + 0j if x[0] >= nyq else complex(math.cos(2 * math.pi * x[0] * Ts), math.sin(2 * math.pi * x[0] * Ts))
            with np.errstate(all="ignore"):
                a, b, c_, d = (horner(cf, z) for cf in coef)
                C = np.array([a / b if b != 0 else complex(math.inf, 0)])
                G = np.array([c_ / d if d != 0 else complex(math.inf, 0)])
                return C, G, C * G
        z = np.exp(2j * math.pi * x * Ts)
        z = np.where(x >= nyq, -1.0 + 0j, z)
        with np.errstate(all="ignore"):
            C = np.polyval(nC, z) / np.polyval(dC, z)
            G = np.polyval(nG, z) / np.polyval(dG, z)
            return C, G, C * G

    def of_loop(kind, scale=1.0):
        def g(x):
            C, G, L = cg(x)
            with np.errstate(all="ignore"):
                if kind == "T":
                    v = L / (1.0 + L)
                elif kind == "D":
                    v = (1.0 - L) / (1.0 + L)
                else:
                    v = C / (1.0 + L)
                # |L| or |C| infinite (a pole on the circle): the limits 1, 1 and 1/|G|
                lim = {"T": 1.0, "D": 1.0}.get(kind)
                v = np.abs(v)
                bad = ~np.isfinite(v)
                if np.any(bad):
                    v = np.where(bad, lim if lim is not None else 1.0 / np.abs(G), v)
            return scale * v
        return g

    T = of_loop("T")
    funs = {"complementary_peak": T, "disk_margin": of_loop("D", 0.5), "noise_gain": of_loop("N")}
    res = {}
    want = set(only) if only is not None else {"complementary_peak", "disk_margin", "noise_gain", "unmodelled_dynamics"}
    if "complementary_peak" in want:
        res["complementary_peak"], res["complementary_peak_hz"] = _maximum(T, f)
    if "disk_margin" in want:
        half, res["disk_margin_hz"] = _maximum(funs["disk_margin"], f)
        alpha = 1.0 / half if half > 0 else math.inf
        res["disk_margin_alpha"] = alpha
        res["disk_margin_deg"] = math.degrees(2.0 * math.atan(alpha / 2.0))
        if alpha >= 2.0:
            res["disk_margin_gain_db"] = [-math.inf, math.inf]
        else:
            res["disk_margin_gain_db"] = [20.0 * math.log10((1 - alpha / 2) / (1 + alpha / 2)),
                                          20.0 * math.log10((1 + alpha / 2) / (1 - alpha / 2))]
    if "noise_gain" in want:
        res["noise_gain"], res["noise_gain_hz"] = _maximum(funs["noise_gain"], f)
    if weight is not None and "unmodelled_dynamics" in want:
        funs["unmodelled_dynamics"] = lambda x: weight_magnitude(x, weight, band_top_hz) * T(x)
        res["unmodelled_dynamics_peak"], res["unmodelled_dynamics_hz"] = _maximum(funs["unmodelled_dynamics"], f)
    # each function itself, for where a certificate says it binds (a maximum approached at DC, or flat, sits
    # anywhere its value is)
    res["functions"] = funs
    if len(_CACHE) > 2000:
        _CACHE.clear()
    _CACHE[key] = dict(res)
    return res


def requirements(pm, c: dict, limits: dict, stable: bool) -> dict:
    """The closed-loop peak requirements a spec asks of one plant: name -> (value, limit, kind, passed).

    An unstable loop fails each, its value the worst (inf; -inf for the disk margin's minimum);
    ``unmodelled_dynamics`` (limit 1) holds only when max |W T| < 1.
    """
    asked = [n for n, (k, _) in LOOP_REQ_KEYS.items() if limits.get(k) is not None]
    if not asked:
        return {}
    w = weight_of(limits["unmodelled_dynamics"]) if limits.get("unmodelled_dynamics") is not None else None
    p = peaks(pm.num, pm.den, c["num"], c["den"], pm.Ts, pm.band_hz[1], w, only=tuple(sorted(asked)))
    out = {}
    for n in asked:
        key, kind = LOOP_REQ_KEYS[n]
        if n == "unmodelled_dynamics":
            v = p["unmodelled_dynamics_peak"] if stable else math.inf
            out[n] = (v, 1.0, "max", bool(stable and v < 1.0))
        elif kind == "max":
            v = p[n] if stable else math.inf
            out[n] = (v, limits[key], "max", bool(stable and v <= limits[key]))
        else:
            v = p["disk_margin_deg"] if stable else -math.inf
            out[n] = (v, limits[key], "min", bool(stable and v >= limits[key]))
    return out


def compare(cx, where: str, pm, c: dict, fd: dict, limits: dict) -> None:
    """Compare the peak fields a frequency section (or a member's) holds with the re-derived ones.

    Fields absent from ``fd`` (certificates written before they existed) are not asked for. Values
    agree to 1e-6 relative (each is a refined maximum of a smooth function, reproducible to ~1e-12);
    the frequency where a smooth maximum sits only to ~sqrt of that: 1e-4 relative.
    """
    if not any(k in fd for k in VALUE_KEYS + HZ_KEYS + ("disk_margin_gain_db", "unmodelled_dynamics_weight")):
        return
    spec_w = limits.get("unmodelled_dynamics")
    w = weight_of(spec_w) if spec_w is not None else None
    if w is None and ("unmodelled_dynamics_peak" in fd or "unmodelled_dynamics_weight" in fd):
        cx.problem(where, "unmodelled_dynamics_peak reported, but the spec asks no unmodelled_dynamics")
        return
    mine = peaks(pm.num, pm.den, c["num"], c["den"], pm.Ts, pm.band_hz[1], w)
    for k in VALUE_KEYS:
        if k in fd:
            cx.close(where, k, mine.get(k), fd[k], stat=k)
    for k in HZ_KEYS:
        if k not in fd:
            continue
        # the peak's own value (|(S - T)/2| for the disk margin) at the certificate's frequency: where a maximum is
        # approached towards DC (|T| of a loop with integral action) the grids' lowest points (1e-6 Hz here) differ,
        # so the frequency is accepted when the function reaches the peak there (1e-6 relative) or lies within 1e-4
        base = k[:-3]
        peak = (1.0 / mine["disk_margin_alpha"] if base == "disk_margin" else
                mine["unmodelled_dynamics_peak"] if base == "unmodelled_dynamics" else mine[base])
        try:
            f_cert = float(fd[k])
            there = float(mine["functions"][base](np.array([f_cert]))[0]) if 0 < f_cert <= 0.5 / pm.Ts else math.nan
        except (TypeError, ValueError):
            there = math.nan
        if not math.isclose(there, peak, rel_tol=1e-6):
            cx.close(where, k, mine.get(k), fd[k], rtol=1e-4, atol=1e-9, stat=k,
                     note=f"the peak {peak!r} is not reached there: {there!r}")
    if "disk_margin_gain_db" in fd:
        for i in range(2):
            cx.close(where, f"disk_margin_gain_db[{i}]", mine["disk_margin_gain_db"][i], fd["disk_margin_gain_db"][i],
                     stat="disk_margin_gain_db")
    rec = fd.get("unmodelled_dynamics_weight")
    if rec is not None:
        for k, v in (("in_band_pct", 100 * w[0]), ("beyond_pct", 100 * w[1]), ("from", w[2]),
                     ("band_top_hz", pm.band_hz[1])):
            cx.close(where, f"unmodelled_dynamics_weight.{k} (spec and plant file)", v, rec.get(k), rtol=1e-12)
