"""A spec as the reference search sees it: plant, sampled scenarios, limits, and the search box.

Spec and plant files are read by the independent checker (``read_spec``, ``build_plant``,
``quantity``); everything else here is this package's own code.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import ROOT, load_checker

SUPPORTED = ("pid", "lqr")


# ----------------------------------------------------------------------------------------------
# plant realisations (own code)
# ----------------------------------------------------------------------------------------------
def padded_num(num, den) -> np.ndarray:
    """Numerator padded to the denominator's length (descending powers, monic den assumed)."""
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    n = len(den) - 1
    b = np.zeros(n + 1)
    b[n + 1 - len(num):] = num
    return b


def observable_ss(num, den):
    """Observable canonical form: x_i' = -a_i x_1 + x_{i+1} + beta_i u, y = x_1 + D u.

    The same basis as the checker's simulator (so the self-test can compare bit for bit);
    written here from the definition.
    """
    den = np.asarray(den, float)
    b = padded_num(num, den)
    n = len(den) - 1
    D = float(b[0])
    a = den[1:]
    A = np.zeros((n, n))
    if n:
        A[:, 0] = -a
        A[:-1, 1:] += np.eye(n - 1)
    B = np.array([b[i + 1] - a[i] * D for i in range(n)], float)
    C = np.zeros(n)
    if n:
        C[0] = 1.0
    return A, B, C, D


def controllable_ss(num, den):
    """Controllable canonical form (the LQR family's plant basis): A[0, :] = -a, B = e_1, C = b - D a."""
    den = np.asarray(den, float)
    b = padded_num(num, den)
    n = len(den) - 1
    D = float(b[0])
    A = np.zeros((n, n))
    if n:
        A[0, :] = -den[1:]
        if n > 1:
            A[1:, :-1] = np.eye(n - 1)
    B = np.zeros(n)
    if n:
        B[0] = 1.0
    C = b[1:] - D * den[1:]
    return A, B, C, D


def dominant_time_constant(den, Ts: float) -> float:
    """-Ts / ln p of the largest real pole 0 < p < 1 (1 s if none)."""
    poles = np.roots(np.asarray(den, float))
    real = [abs(p.real) for p in poles if abs(p.imag) < 1e-9 and 0 < p.real < 1]
    if not real:
        return 1.0
    return -Ts / math.log(max(real))


# ----------------------------------------------------------------------------------------------
# box
# ----------------------------------------------------------------------------------------------
@dataclass
class Box:
    """Search coordinates; a coordinate with lower == upper is fixed (not searched)."""

    coordinates: list
    lower: np.ndarray
    upper: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def free(self) -> np.ndarray:
        return np.flatnonzero(self.upper > self.lower)

    def full(self, Xf: np.ndarray) -> np.ndarray:
        """(S, n_free) free coordinates -> (S, n_all) with the fixed ones filled in."""
        Xf = np.atleast_2d(Xf)
        X = np.tile(self.lower, (Xf.shape[0], 1))
        X[:, self.free] = Xf
        return X

    def as_dict(self) -> dict:
        d = {"coordinates": list(self.coordinates), "lower": self.lower.tolist(), "upper": self.upper.tolist(),
             "searched": [self.coordinates[i] for i in self.free]}
        d.update(self.info)
        return d


SAT_FACTOR_MAX = 0.9   # the brief's; override with reference_search.py --sat-factor-max (synth's engine: 0.98 now)


def _seconds(v, Q) -> float:
    return Q.quantity(v, "s")


def _range(v, default):
    v = default if v is None else v
    if isinstance(v, (list, tuple)):
        return float(v[0]), float(v[1])
    return float(v), float(v)


def pid_box(ctrl: dict, K0: float, tau: float, Ts: float, Q, sat_max: float = SAT_FACTOR_MAX) -> tuple:
    """The engine's PID box (the brief's definition) and the coordinate -> gains map.

    Returns
    -------
    box : Box
    gains : callable
        (S, 7) coordinates -> (Kp, Ki, Kd, T, Ka, b, c) arrays (b, c: setpoint weights of the
        proportional and derivative terms, u = Kp (b r - y) + Ki I(r - y) + Kd D(c r - y)).
    cfg : dict
        form, ka_mode ('factor' | 'fixed' | 'range'), derivative flag.
    """
    form = str(ctrl.get("form", "zoh"))
    K0a = max(abs(K0), 1e-300)
    sgn = 1.0 if K0 >= 0 else -1.0
    kd_unit = 1e-3 * tau / K0a
    sw = ctrl.get("setpoint_weights") or {}
    bw, cw = _range(sw.get("b"), 1.0), _range(sw.get("c"), 1.0)
    lo = np.array([-3.0, -3.0, -math.asinh(1e3), math.log10(0.001), 0.0, bw[0], cw[0]])
    hi = np.array([2.0, 3.0, math.asinh(1e3), math.log10(0.1), sat_max, bw[1], cw[1]])
    names = ["log10 |Kp| K0", "log10 |Ki| K0 tau", "asinh(Kd K0 / (1e-3 tau))", "log10 T/s", "saturated-mode factor",
             "setpoint weight b", "setpoint weight c"]
    gb = ctrl.get("gains") or {}
    if gb.get("Kp") is not None:
        lo[0], hi[0] = sorted(math.log10(max(abs(float(v)) * K0a, 1e-300)) for v in gb["Kp"])
    if gb.get("Ki") is not None:
        lo[1], hi[1] = sorted(math.log10(max(abs(float(v)) * K0a * tau, 1e-300)) for v in gb["Ki"])
    if gb.get("Kd") is not None:
        lo[2], hi[2] = (math.asinh(float(v) / kd_unit) for v in gb["Kd"])
    derivative = bool(ctrl.get("derivative", True))
    if not derivative:
        lo[2] = hi[2] = 0.0
    df = ctrl.get("derivative_filter", {"min": 0.001, "max": 0.1})
    if isinstance(df, dict):
        lo[3], hi[3] = math.log10(_seconds(df["min"], Q)), math.log10(_seconds(df["max"], Q))
    else:
        lo[3] = hi[3] = math.log10(_seconds(df, Q))
    if form == "tustin" or not derivative:
        hi[3] = lo[3]
    aw = ctrl.get("anti_windup", "auto")
    ka_mode = "factor"
    if isinstance(aw, dict):
        ka_mode = "range"
        lo[4], hi[4] = float(aw["min"]), float(aw["max"])
        names[4] = "Ka"
    elif aw != "auto" and aw is not None:
        ka_mode = "fixed"
        lo[4] = hi[4] = float(aw)
        names[4] = "Ka"

    def gains(X):
        X = np.atleast_2d(X)
        Kp = sgn * 10.0 ** X[:, 0] / K0a
        Ki = sgn * 10.0 ** X[:, 1] / (K0a * tau)
        Kd = np.sinh(X[:, 2]) * kd_unit
        T = 10.0 ** X[:, 3]
        if ka_mode == "factor":
            Ka = (1.0 - X[:, 4]) / (Ts * Ki)
        else:
            Ka = X[:, 4].copy()
        return Kp, Ki, Kd, T, Ka, X[:, 5].copy(), X[:, 6].copy()

    box = Box(names, lo, hi, {"K0": K0, "tau_s": tau, "Ts": Ts, "anti_windup": ka_mode, "form": form})
    return box, gains, {"form": form, "ka_mode": ka_mode, "derivative": derivative}


LQR_DEFAULT_ANTI_WINDUP = "auto"   # synth's LQRConfig default (working tree); HEAD's was Ka = 0


def lqr_box(ctrl: dict, sat_max: float = SAT_FACTOR_MAX) -> tuple:
    """log10 q, log10 q_i, log10 observer_factor over the spec's ranges (a fixed value is fixed), and the
    integrator's saturated-mode factor 1 - Ka Ki in [0, 0.9] (``anti_windup: auto``, the default) or Ka
    (a number, fixed)."""
    w = ctrl.get("weights") or {}
    structure = str(w.get("structure", "output"))
    qr = _range(w.get("q"), (1e-4, 1e2))
    qir = _range(w.get("q_i"), (1e-6, 1e1)) if structure == "output" else (1.0, 1.0)
    observer = str(ctrl.get("observer", "poles"))
    fr = _range(ctrl.get("observer_factor"), 10.0) if observer == "poles" else (10.0, 10.0)
    aw = ctrl.get("anti_windup", LQR_DEFAULT_ANTI_WINDUP)
    lo = np.array([math.log10(qr[0]), math.log10(qir[0]), math.log10(fr[0]), 0.0])
    hi = np.array([math.log10(qr[1]), math.log10(qir[1]), math.log10(fr[1]), sat_max])
    names = ["log10 q", "log10 q_i", "log10 observer_factor", "integrator saturated-mode factor"]
    ka_mode = "factor"
    if aw != "auto" and aw is not None:
        ka_mode = "fixed"
        lo[3] = hi[3] = float(aw)
        names[3] = "Ka"
    cfg = {"structure": structure, "r": float(w.get("r", 1.0)), "observer": observer,
           "kalman": ctrl.get("kalman"), "ka_mode": ka_mode}
    box = Box(names, lo, hi, {"structure": structure, "observer": observer, "r": cfg["r"], "anti_windup": ka_mode})
    return box, cfg


# ----------------------------------------------------------------------------------------------
# problem
# ----------------------------------------------------------------------------------------------
@dataclass
class Problem:
    """Everything an evaluation needs, as flat arrays for the kernel."""

    stem: str
    spec_path: Path
    family: str
    plant: object                 # checker PlantModel
    spec: object                  # checker SpecData
    Ts: float
    u_min: float
    u_max: float
    # plant, observable canonical form (the simulation basis)
    Ap: np.ndarray
    Bp: np.ndarray
    Cp: np.ndarray
    Dp: float
    # scenarios, concatenated
    R: np.ndarray
    Dist: np.ndarray
    Noise: np.ndarray
    Tt: np.ndarray
    sc_off: np.ndarray            # (S + 1,)
    sc_first: np.ndarray          # (S,) first event sample, relative to the scenario
    sc_names: list
    # steps (only scenarios with step_metrics)
    st_sc: np.ndarray
    st_ka: np.ndarray
    st_k0: np.ndarray
    st_k1: np.ndarray
    st_start: np.ndarray
    st_value: np.ndarray
    st_band: np.ndarray
    st_label: list
    # limits (nan: not asked)
    st_over_max: np.ndarray
    st_under_max: np.ndarray
    st_rise_max: np.ndarray
    st_settle_max: np.ndarray
    sc_track_max: np.ndarray
    sc_ucmd_max: np.ndarray
    sc_sat_max: np.ndarray
    pm_min: float
    gm_min: float
    ms_max: float
    crossover_max: float
    zsse: bool
    box: Box
    gains: object = None          # PID: coordinates -> gains
    cfg: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)

    @property
    def n_steps(self) -> int:
        return int(self.st_sc.size)

    @property
    def n_scen(self) -> int:
        return int(self.sc_off.size - 1)


def _spec_doc(path: Path) -> dict:
    return load_checker().load_yaml(path) or {}


def plant_path(name: str) -> Path:
    p = Path(name)
    if p.suffix in (".yaml", ".yml") and p.is_file():
        return p
    return ROOT / "plants" / f"{Path(name).name}.yaml"


def skip_reason(path: Path) -> str | None:
    """Why a spec is outside what the reference supports (None: supported)."""
    doc = _spec_doc(path)
    fam = (doc.get("controller") or {}).get("family")
    if fam not in SUPPORTED:
        return f"controller family {fam!r} (only pid and lqr are supported)"
    names = []
    if doc.get("plant") is not None:
        names.append(doc["plant"])
    for nm in doc.get("plants") or []:
        if nm not in names:
            names.append(nm)
    if len(names) != 1:
        return f"{len(names)} plants (shared / multi-plant specs are not supported)"
    if doc.get("expect_infeasible"):
        return "expect_infeasible (nothing to optimise)"
    for u in doc.get("uncertainty") or []:
        if u.get("design_samples") or u.get("min_pass_fraction") is not None:
            return "robust design (uncertainty members join synthesis / a pass-fraction requirement)"
    return None


EXTRA_KEYS = ("undershoot_max", "peak_sensitivity_max", "crossover_max")


def _extra_limits(doc: dict, ck) -> tuple:
    """Requirements newer than the checker's table, read from the spec file here.

    * ``undershoot_max`` (%; global, and per scenario): max(0, -min e) / S * 100 (the checker's
      ``step_metrics`` computes it), the response moving the wrong way first;
    * ``peak_sensitivity_max``: Ms = max |1/(1+L)| over (0, Nyquist] (and a stable loop);
    * ``crossover_max`` (Hz): the highest frequency at which |L| >= 1 (the last gain crossover;
      Nyquist when |L| >= 1 there).

    Returns (undershoot global, {scenario: undershoot}, Ms limit, crossover limit Hz); NaN: not asked.
    """
    req = doc.get("requirements") or {}
    g = req.get("undershoot_max")
    glob = ck.quantity(g, "%") if g is not None else math.nan
    per = {}
    for sc in doc.get("scenarios") or []:
        v = (sc.get("requirements") or {}).get("undershoot_max")
        if v is not None:
            per[sc["name"]] = ck.quantity(v, "%")
    ms = float(req["peak_sensitivity_max"]) if req.get("peak_sensitivity_max") is not None else math.nan
    xo = ck.quantity(req["crossover_max"], "Hz") if req.get("crossover_max") is not None else math.nan
    return glob, per, ms, xo


def load_problem(path, sat_max: float | None = None) -> Problem:
    """Read a spec (single plant, pid or lqr family) into a :class:`Problem`.

    ``sat_max``: largest saturated-mode factor of the box (default ``SAT_FACTOR_MAX``).
    """
    sat_max = SAT_FACTOR_MAX if sat_max is None else float(sat_max)
    ck = load_checker()
    path = Path(path)
    if not path.is_absolute():
        path = ROOT / path
    doc = _spec_doc(path)
    pname = doc.get("plant") or (doc.get("plants") or [None])[0]
    pm = ck.build_plant(plant_path(pname))
    spec = ck.read_spec(path, pm.output_unit, pm.Ts)
    unknown = [k for k in spec.unknown if not (k.endswith(".undershoot_max") or k in
                                                ("requirements.peak_sensitivity_max", "requirements.crossover_max"))]
    if unknown:
        raise ValueError(f"{path.name}: requirement keys the reference does not know: {unknown}")
    Ts = pm.Ts
    Ap, Bp, Cp, Dp = observable_ss(pm.num, pm.den)
    R, Dd, W, Tt, off, first, names = [], [], [], [], [0], [], []
    st = {k: [] for k in ("sc", "ka", "k0", "k1", "start", "value", "band", "over", "under", "rise", "settle")}
    # requirement keys this reference knows beyond the checker's (read from the spec file here)
    under_g, under_sc, ms_max, xo_max = _extra_limits(doc, ck)
    labels = []
    nan = math.nan
    track, ucmd, sat = [], [], []
    for i, sc in enumerate(spec.scenarios):
        R.extend(sc.r)
        Dd.extend(sc.d)
        W.extend(sc.noise)
        Tt.extend(sc.t)
        off.append(off[-1] + sc.N)
        first.append(sc.first_event_k)
        names.append(sc.name)
        lim = sc.limits
        track.append(lim.get("tracking_error_max", nan))
        ucmd.append(lim.get("commanded_voltage_max", nan))
        sat.append(lim.get("saturated_time_max", nan))
        if not sc.step_metrics:
            continue
        for w in sc.windows:
            ka = w.k0 - 1 if w.k0 > 0 else w.k0
            if w.k1 - ka < 2:
                continue
            st["sc"].append(i)
            st["ka"].append(ka)
            st["k0"].append(w.k0)
            st["k1"].append(w.k1)
            st["start"].append(w.start)
            st["value"].append(w.value)
            st["band"].append(lim.get("settling_band", 5.0))
            st["over"].append(lim.get("overshoot_max", nan))
            st["under"].append(under_sc.get(sc.name, lim.get("undershoot_max", under_g)))
            st["rise"].append(lim.get("rise_time_max", nan))
            st["settle"].append(lim.get("settling_time_max", nan))
            labels.append(f"{sc.name} step {w.index}")
    ctrl = spec.controller
    fam = ctrl.get("family")
    if fam == "pid":
        K0 = pm.dc_gain
        tau = max(dominant_time_constant(pm.den, Ts), Ts)
        box, gains, cfg = pid_box(ctrl, K0, tau, Ts, ck, sat_max)
    elif fam == "lqr":
        box, cfg = lqr_box(ctrl, sat_max)
        gains = None
        if Dp != 0.0:
            raise ValueError(f"{path.name}: the lqr family needs a strictly proper plant (D = {Dp})")
        A, B, C, _ = controllable_ss(pm.num, pm.den)
        cfg.update(A=A, B=B, C=C)
    else:
        raise ValueError(f"{path.name}: family {fam!r} not supported")
    lim = spec.limits
    I = lambda v: np.asarray(v, np.int64)
    F = lambda v: np.asarray(v, float)   
    return Problem(
        stem=path.stem, spec_path=path, family=fam, plant=pm, spec=spec, Ts=Ts, u_min=spec.u_min, u_max=spec.u_max,
        Ap=Ap, Bp=Bp, Cp=Cp, Dp=float(Dp), R=F(R), Dist=F(Dd), Noise=F(W), Tt=F(Tt), sc_off=I(off), sc_first=I(first),
        sc_names=names, st_sc=I(st["sc"]), st_ka=I(st["ka"]), st_k0=I(st["k0"]), st_k1=I(st["k1"]),
        st_start=F(st["start"]), st_value=F(st["value"]), st_band=F(st["band"]), st_label=labels,
        st_over_max=F(st["over"]), st_under_max=F(st["under"]), st_rise_max=F(st["rise"]), st_settle_max=F(st["settle"]),
        sc_track_max=F(track), sc_ucmd_max=F(ucmd), sc_sat_max=F(sat),
        pm_min=float(lim.get("phase_margin_min", nan)), gm_min=float(lim.get("gain_margin_min", nan)),
        ms_max=ms_max, crossover_max=xo_max,
        zsse=bool(lim.get("zero_steady_state_error", False)), box=box, gains=gains, cfg=cfg)
