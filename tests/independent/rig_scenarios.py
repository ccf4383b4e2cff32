"""What a rig needs, re-derived without synth: input dead time, computation delay, sensor-noise voltage, load steps.

Part of the independent checker (``checker.py``): it shares no code with ``synth``. From the
README's definitions:

* a plant file's ``input_delay`` and a spec's ``computation_delay`` are z^-N on the model: N more
  zeros at the end of the denominator (every realisation, margin and simulation then has them);
  the certificate records the spec's delay as ``computation_delay_samples``;
* ``input_noise_rms``: noise_std x ||C S||_2, the H2 norm of the linear loop from the measurement
  noise to the controller's output. Here it is the square root of the sum of the squared impulse
  response of the closed loop (built here from the plant's observable form and the certificate's
  realisation), summed in blocks until the state has decayed below 1e-17 of its start (not a
  Lyapunov equation, as synth solves);
* a load event sets the voltage l added at the plant's input after the saturation and after every
  input delay: the plant's output is G(z) u + G0(z) l, G0 the model without its trailing z^-N.
  The plant is linear, so the load's part G0 l does not depend on the controller: it is computed
  here once per scenario and plant, open loop, and added to the output disturbance d, and every
  loop of the checker (linear, MPC, uncertainty members) then runs as it does without a load
  (synth instead feeds l into its delay-line kernel, after the delay line);
* each load event is judged from its sample to the sample of the scenario's next event of any
  kind (exclusive) or the end: ``peak_error`` max |r - y|, ``iae`` sum |r - y| Ts, ``recovery_time``
  t_j - t_k0 with j the first sample from which |r - y| <= recovery_band to the window's end (0 if
  it never leaves the band, inf if the last sample is outside); a scenario's value is the worst
  event's; a step before a load event is judged up to the load's sample.
"""
from __future__ import annotations

import copy
import math
import re
from dataclasses import replace

import numpy as np

RIG_REQS = {"input_noise_rms": "input_noise_rms_max", "peak_error": "peak_error_max", "iae": "iae_max",
            "recovery_time": "recovery_time_max"}
RIG_METRIC = {"input_noise_rms": "input_noise_rms_V", "peak_error": "load_peak_error", "iae": "load_iae",
              "recovery_time": "load_recovery_time_s"}
RIG_KEYS = ("input_noise_rms_max", "peak_error_max", "iae_max", "recovery_time_max", "recovery_band")
LOAD_REQS = ("peak_error", "iae", "recovery_time")
RTOL_H2 = 1e-6   # the impulse-response sum against synth's Lyapunov solution
ATOL = 1e-9


_CHECKER = None  # the checker module: checker.py loads this one by path and sets it (its quantity and YAML reading)


def _ck():
    return _CHECKER


# ------------------------------------------------------------------------------------------------
# delays
# ------------------------------------------------------------------------------------------------
def delay_samples(value, Ts: float, what: str) -> int:
    """``'N samples'``, an int, ``{value: .., round: true}`` or a time that is a multiple of Ts (s), in samples."""
    if value is None:
        return 0
    rnd = False
    if isinstance(value, dict):
        value, rnd = value.get("value"), bool(value.get("round", False))
    if isinstance(value, bool):
        raise ValueError(f"{what}: not a delay: {value!r}")
    if isinstance(value, int):
        n = float(value)
    else:
        m = re.fullmatch(r"\s*([-+]?[0-9]+)\s*samples?\s*", str(value))
        n = float(m.group(1)) if m else _ck().quantity(value, "s") / Ts
        if abs(n - round(n)) > 1e-9 * max(1.0, abs(n)) and not rnd:
            raise ValueError(f"{what} {value!r} is not a whole number of samples at Ts = {Ts} s")
    if n < 0:
        raise ValueError(f"{what} must not be negative: {value!r}")
    return int(round(n))


def plant_input_delay(doc: dict, Ts: float) -> int:
    """A plant file's ``input_delay`` in samples (0 without one)."""
    return delay_samples(doc.get("input_delay"), Ts, "input_delay")


def spec_delay(spec_file, Ts: float) -> int:
    """A spec's ``computation_delay`` in samples (0 without one)."""
    return delay_samples((_ck().load_yaml(spec_file) or {}).get("computation_delay"), Ts, "computation_delay")


def with_computation_delay(pm, spec_file):
    """The plant model with the spec's computation delay as z^-N on it."""
    N = spec_delay(spec_file, pm.Ts)
    return replace(pm, den=tuple(pm.den) + (0.0,) * N) if N else pm


def undelayed(num, den) -> tuple:
    """num/den without its trailing z^-N (den's trailing zeros, at most the relative degree): the load's path."""
    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.asarray(den, float)
    k = 0
    while k < len(den) - 1 and den[len(den) - 1 - k] == 0.0 and (len(den) - 1 - k) - 1 >= len(num) - 1:
        k += 1
    return num, den[:len(den) - k]


# ------------------------------------------------------------------------------------------------
# the spec's rig entries
# ------------------------------------------------------------------------------------------------
def augment(cx, spec, spec_file, cert: dict, Ts: float, out_unit: str) -> None:
    """Attach each scenario's load and rig limits (``sc.rig``), cut its steps at load events, and check the
    certificate's computation delay; the rig keys are then known to the checker (removed from ``spec.unknown``)."""
    ck = _ck()
    doc = ck.load_yaml(spec_file) or {}
    cx.equal("computation delay", "computation_delay_samples (spec vs certificate)",
             delay_samples(doc.get("computation_delay"), Ts, "computation_delay"),
             cert.get("computation_delay_samples") or 0)
    glob = doc.get("requirements") or {}

    def limits(block):
        out = {}
        for k in RIG_KEYS:
            v = block.get(k)
            if v is None:
                continue
            if k == "iae_max" and isinstance(v, str):
                v = re.sub(r"\s*[*·]?\s*s\s*$", "", v)
            out[k] = ck.quantity(v, {"input_noise_rms_max": "V", "recovery_time_max": "s"}.get(k, out_unit))
        return out
    g = limits(glob)
    spec.unknown[:] = [u for u in spec.unknown if u.split(".")[-1] not in RIG_KEYS]
    by_name = {s["name"]: s for s in doc.get("scenarios") or []}
    for sc in spec.scenarios:
        raw = by_name[sc.name]
        own = limits(raw.get("requirements") or {})
        lim = {**g, **own}
        loads = [(ck.quantity(e["at"], "s"), ck.quantity(e["value"], "V")) for e in raw.get("load") or []]
        if raw.get("noise_std") is None:
            lim.pop("input_noise_rms_max", None)
        if not loads:
            for k in ("peak_error_max", "iae_max", "recovery_time_max"):
                lim.pop(k, None)
        lev = [0.0] * sc.N
        wins = []
        if loads:
            times = sorted([a for a, _ in loads] + [e[0] for e in sc.events]
                           + [ck.quantity(e["at"], "s") for e in raw.get("disturbance") or []])
            for i, (at, value) in enumerate(loads):
                for k in range(sc.N):
                    if sc.t[k] >= at - 1e-9:
                        lev[k] = value
                k0 = next((k for k in range(sc.N) if sc.t[k] >= at - 1e-9), sc.N)
                later = [a for a in times if a > at + 1e-9]
                k1 = next((k for k in range(sc.N) if sc.t[k] >= later[0] - 1e-9), sc.N) if later else sc.N
                wins.append((i, k0, max(k1, min(k0 + 1, sc.N)), at, value))
            for w in sc.windows:  # a step is judged up to the next event, a load event included
                w.k1 = min([w.k1] + [k0 for _, k0, _, _, _ in wins if k0 > w.k0])
        std = ck.quantity(raw["noise_std"], out_unit) if raw.get("noise_std") is not None else 0.0
        sc.rig = {"limits": lim, "load": lev, "windows": wins, "noise_std": std}


def has_load(sc) -> bool:
    return bool(getattr(sc, "rig", None) and sc.rig["windows"])


def _active(sc, cs: dict) -> bool:
    rig = getattr(sc, "rig", None)
    asked = bool(rig and (rig["windows"] or rig["limits"]))
    return asked or any(r.get("name") in RIG_REQS for r in cs.get("requirements") or [])


def strip(sc, cs: dict) -> dict:
    """The certificate's scenario without what this module checks (the rig requirements, and the scenario's
    verdict, which :func:`check` compares); unchanged for a scenario without any."""
    if not _active(sc, cs):
        return cs
    out = copy.copy(cs)
    out["requirements"] = [r for r in cs.get("requirements") or [] if r.get("name") not in RIG_REQS]
    out.pop("passed", None)
    return out


# ------------------------------------------------------------------------------------------------
# the loop with a load, and the noise's H2 norm
# ------------------------------------------------------------------------------------------------
def load_output(pm, lv) -> list:
    """G0(z) l: the plant's output from the load alone (observable form of the undelayed model, at rest)."""
    n0, d0 = undelayed(pm.num, pm.den)
    A, B, C, D = _ck().observable_matrices(n0, d0)
    x = np.zeros(A.shape[0])
    out = []
    for lk in lv:
        out.append(float(C @ x) + D * lk)
        x = A @ x + B * lk
    return out


def loaded(sc, pm):
    """The scenario with its load's output G0 l added to the output disturbance (``sc`` itself without a load)."""
    if not has_load(sc):
        return sc
    yl = load_output(pm, sc.rig["load"])
    out = replace(sc, d=[a + b for a, b in zip(sc.d, yl)])
    out.rig = sc.rig
    return out


def csv_output(traj, nm: str, cs: dict):
    """y of synth's CSV of an MPC scenario (replayed through the checker's law), or None."""
    if not traj:
        return None
    from pathlib import Path
    path = Path(traj) / f"{nm}.csv"
    if not path.is_file():
        path = Path(traj) / (cs.get("csv") or f"{nm}.csv")
    return _ck().read_csv(path)["y"] if path.is_file() else None


def noise_h2(pm, ctrl, block: int = 512, max_samples: int = 5_000_000) -> float:
    """||C S||_2 from the squared impulse response of the closed loop from the measurement noise to u."""
    Ap, Bp, Cp, Dp = _ck().observable_matrices(pm.num, pm.den)
    n, m = Ap.shape[0], ctrl.m
    s = 1.0 / (1.0 - ctrl.Dy * Dp)
    # u = s (Cc xc + Dy (Cp x + n)); x' = Ap x + Bp u; xc' = Ac xc + By (Cp x + Dp u + n)
    ku = np.concatenate([s * ctrl.Dy * Cp, s * ctrl.C])
    A = np.zeros((n + m, n + m))
    A[:n] = np.concatenate([Ap, np.zeros((n, m))], axis=1) + np.outer(Bp, ku)
    A[n:] = np.concatenate([np.outer(ctrl.By, Cp), ctrl.A], axis=1) + np.outer(ctrl.By * Dp, ku)
    b = np.concatenate([Bp * s * ctrl.Dy, ctrl.By * (1.0 + Dp * s * ctrl.Dy)])
    if n + m and np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        return math.inf
    total = (s * ctrl.Dy) ** 2
    if n + m == 0:
        return math.sqrt(total)
    X = np.empty((n + m, block))
    x = b.copy()
    for j in range(block):  # A^0 b .. A^(L-1) b
        X[:, j] = x
        x = A @ x
    AL = np.linalg.matrix_power(A, block)
    start = float(np.max(np.abs(X)))
    done = 0
    while done < max_samples:
        h = ku @ X
        total += float(h @ h)
        done += block
        if float(np.max(np.abs(X))) <= 1e-17 * start:
            break
        X = AL @ X
    return math.sqrt(total)


def load_values(sc, y, Ts: float) -> list:
    """Per load event: peak error, IAE and recovery time (None without a recovery band)."""
    band = sc.rig["limits"].get("recovery_band")
    out = []
    for i, k0, k1, at, value in sc.rig["windows"]:
        e = [abs(sc.r[k] - y[k]) for k in range(k0, min(k1, sc.N))]
        fin = all(math.isfinite(v) for v in e)
        pk = max(e) if (e and fin) else (0.0 if not e else math.inf)
        ia = sum(e) * Ts if fin else math.inf
        rec = None
        if band is not None:
            outside = [j for j, v in enumerate(e) if not v <= band]
            if not outside:
                rec = 0.0
            elif outside[-1] == len(e) - 1:
                rec = math.inf
            else:
                rec = sc.t[k0 + outside[-1] + 1] - sc.t[k0]
        out.append({"at_s": at, "value_V": value, "peak_error": pk, "iae": ia, "recovery_time_s": rec})
    return out


def member_items(sc, pm, ctrl, y) -> list:
    """The rig requirements of a scenario on one plant as (name, value, limit, kind, step) for a member's verdict."""
    rig = getattr(sc, "rig", None)
    if not rig:
        return []
    lim = rig["limits"]
    out = []
    if "input_noise_rms_max" in lim:
        out.append(("input_noise_rms", rig["noise_std"] * noise_h2(pm, ctrl), lim["input_noise_rms_max"], "max", None))
    if rig["windows"]:
        vals = load_values(sc, y, pm.Ts)
        for name, key in (("peak_error", "peak_error"), ("iae", "iae"), ("recovery_time", "recovery_time_s")):
            if RIG_REQS[name] in lim:
                out.append((name, max(v[key] for v in vals), lim[RIG_REQS[name]], "max", None))
    return out


# ------------------------------------------------------------------------------------------------
# the comparison with the certificate
# ------------------------------------------------------------------------------------------------
def check(cx, nm: str, sc, pm, ctrl, y, cs: dict, verdict: bool, unexcused: list | None) -> bool:
    """Compare the rig metrics and requirements of one scenario; returns the scenario's verdict (with ``verdict``,
    the checker's verdict of everything else) and compares it with the certificate's."""
    if not _active(sc, cs):
        return verdict
    ck = _ck()
    rig = getattr(sc, "rig", None) or {"limits": {}, "windows": [], "noise_std": 0.0}
    met = cs.get("metrics") or {}
    mine = {}
    if "input_noise_rms_max" in rig["limits"]:
        mine["input_noise_rms"] = rig["noise_std"] * noise_h2(pm, ctrl)
        if "input_noise_rms_V" in met:
            cx.close(nm, "metrics.input_noise_rms_V (noise_std x ||C S||_2)", mine["input_noise_rms"],
                     met["input_noise_rms_V"], rtol=RTOL_H2, atol=ATOL, stat="input_noise_rms")
    if rig["windows"]:
        if y is None:
            cx.problem(nm, "load events on a scenario without a trajectory to judge them on (MPC without its CSV)")
            return False
        vals = load_values(sc, y, pm.Ts)
        theirs = met.get("loads") or []
        if len(theirs) != len(vals):
            cx.fail(nm, "number of load events", len(vals), len(theirs))
        for j, (a, b) in enumerate(zip(vals, theirs)):
            for k in ("at_s", "value_V", "peak_error", "iae", "recovery_time_s"):
                if a[k] is not None and k in b:
                    cx.close(nm, f"metrics.loads[{j}].{k}", a[k], b[k], stat=f"load {k}")
        mine["peak_error"] = max(v["peak_error"] for v in vals)
        mine["iae"] = max(v["iae"] for v in vals)
        if rig["limits"].get("recovery_band") is not None:
            mine["recovery_time"] = max(v["recovery_time_s"] for v in vals)
        for name in LOAD_REQS:
            if name in mine and RIG_METRIC[name] in met:
                cx.close(nm, f"metrics.{RIG_METRIC[name]}", mine[name], met[RIG_METRIC[name]], stat=f"load {name}")
    asked = {name for name, key in RIG_REQS.items() if key in rig["limits"]}
    seen = set()
    for rq in cs.get("requirements") or []:
        name = rq.get("name")
        if name not in RIG_REQS:
            continue
        seen.add(name)
        if name not in asked or name not in mine:
            cx.problem(nm, f"requirement {name!r} is not asked by the spec: value {rq.get('value')!r}")
            continue
        v, lim = mine[name], rig["limits"][RIG_REQS[name]]
        tol = RTOL_H2 if name == "input_noise_rms" else ck.RTOL
        cx.close(nm, f"{name} value", v, rq.get("value"), rtol=tol, atol=ATOL, stat=f"req {name}")
        cx.close(nm, f"{name} limit (from the spec)", lim, rq.get("limit"), rtol=1e-12, atol=1e-15)
        cx.equal(nm, f"{name} kind", "max", rq.get("kind"))
        ok = bool(v <= lim)
        cx.equal(nm, f"{name} passed (value {v!r} vs spec limit {lim!r})", ok, rq.get("passed"))
        if rq.get("excused_by") is not None:
            cx.problem(nm, f"{name} carries excused_by {rq['excused_by']!r}: no proof entails a rig requirement")
        if not ok and unexcused is not None:
            unexcused.append(f"{nm}: {name}")
        verdict = verdict and ok
    for name in sorted(asked - seen):
        cx.problem(nm, f"certificate omits requirement {name!r}")
        ok = name in mine and bool(mine[name] <= rig["limits"][RIG_REQS[name]])
        verdict = verdict and ok
        if not ok and unexcused is not None:
            unexcused.append(f"{nm}: {name} (omitted)")
    if "passed" in cs:
        cx.equal(nm, "scenario passed", verdict, cs["passed"])
    return verdict
