"""What rounding to float does to an exported law: the float C code's arithmetic, emulated operation by operation.

A float build rounds every coefficient and every product and sum to 24 bits. Whether the law
survives that depends on its realisation: a well-scaled PID moves by 1e-6 V, an observer in
controllable canonical form (coefficients of 1e3 that cancel to volts) by tenths of a volt. The
export must not write a float law that is not the verified one, and it should not need a C
compiler to know, so :func:`float_replay_error` runs the float C code's exact sequence of
float32 operations (the same terms in the same order, zero terms skipped, integrators summed
with compensation) on the verified scenarios, open loop as the replay harness does, and returns
the largest |u_float - u_verified| per scenario. ``tests/export`` pins that it equals what the
compiled harness measures.
"""
from __future__ import annotations

import numba
import numpy as np

__all__ = ["float_replay_error"]


@numba.njit(cache=True, fastmath=False)
def _run(A, Br, By, C, Dr, Dy, Baw, comp, umin, umax, r, y, u_ref):
    """Max |u - u_ref| (V) of the float law from rest on inputs r, y (float64, cast to float32 as the harness does)."""
    n = A.shape[0]
    x = np.zeros(n, np.float32)
    xn = np.zeros(n, np.float32)
    c = np.zeros(n, np.float32)
    zero = np.float32(0.0)
    worst = 0.0
    for k in range(r.shape[0]):
        rk = np.float32(r[k])
        yk = np.float32(y[k])
        # u_cmd = C x (left to right, zero terms skipped), then += (Dr r + Dy y) as one sum
        v = zero
        first = True
        for i in range(n):
            if C[i] != zero:
                t = C[i] * x[i]
                v = t if first else v + t
                first = False
        d = zero
        dfirst = True
        if Dr != zero:
            d = Dr * rk
            dfirst = False
        if Dy != zero:
            t = Dy * yk
            d = t if dfirst else d + t
            dfirst = False
        if first:
            v = d
        elif not dfirst:
            v = v + d
        u = v
        if u > umax:
            u = umax
        elif u < umin:
            u = umin
        du = u - v
        for i in range(n):
            s = zero
            sfirst = True
            if Br[i] != zero:
                s = Br[i] * rk
                sfirst = False
            if By[i] != zero:
                t = By[i] * yk
                s = t if sfirst else s + t
                sfirst = False
            if Baw[i] != zero:
                t = Baw[i] * du
                s = t if sfirst else s + t
                sfirst = False
            for j in range(n):
                if comp[i] and j == i:
                    continue
                if A[i, j] != zero:
                    t = A[i, j] * x[j]
                    s = t if sfirst else s + t
                    sfirst = False
            if comp[i]:  # Kahan: x_i + s with the lost low part carried in c_i
                dd = s - c[i]
                tt = x[i] + dd
                c[i] = (tt - x[i]) - dd
                xn[i] = tt
            else:
                xn[i] = s
        for i in range(n):
            x[i] = xn[i]
        e = abs(np.float64(u) - u_ref[k])
        if e > worst or e != e:
            worst = e
    return worst


def float_replay_error(law, compensated, scenarios) -> list[float]:
    """Max |u_float - u_verified| (V) per scenario of the float build of ``law``.

    Parameters
    ----------
    law : synth.export.c.LinearLaw
        The certified law (double coefficients; rounded to float here, as the C literals are).
    compensated : list of int
        States the float code sums with compensation (``synth.export.c._compensated``).
    scenarios : iterable of (r, y_measured, u)
        Per scenario the reference and the measurement the verified controller saw (output unit)
        and the verified applied voltage (V).
    """
    f = np.float32
    comp = np.zeros(law.n, np.bool_)
    comp[list(compensated)] = True
    args = (np.ascontiguousarray(law.A, f), law.Br.astype(f), law.By.astype(f), law.C.astype(f), f(law.Dr),
            f(law.Dy), law.Baw.astype(f), comp, f(law.u_min), f(law.u_max))
    out = []
    for r, y, u in scenarios:
        out.append(float(_run(*args, np.ascontiguousarray(r, float), np.ascontiguousarray(y, float),
                              np.ascontiguousarray(u, float))))
    return out
