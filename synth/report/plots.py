"""Plots of a compiled spec, drawn from its certificate and CSVs (no re-solving).

Non-interactive matplotlib (Agg); every axis carries its unit.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import LogLocator, MaxNLocator  # noqa: E402
import numpy as np  # noqa: E402

from ..analysis.margins import frequency_grid, loop_response  # noqa: E402

__all__ = ["render_plots", "sequence_plot", "position_sequence_plot", "wrapped_phase_deg", "bode_overlay", "step_overlay"]


def _load_csv(path: Path) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def _thin(d: np.ndarray, n: int = 1500) -> np.ndarray:
    """Rows of ``d`` reduced to about 2n for drawing: each bucket keeps its first, lowest and highest sample of
    every column, so peaks (overshoot) and the voltage's limits stay visible; the figures are drawn from this."""
    N = d.shape[0]
    if N <= 2 * n:
        return d
    b = -(-N // n)                                # bucket length
    pad = np.concatenate([d, np.repeat(d[-1:], n * b - N, axis=0)])
    cols = pad[:, 1:].T.reshape(d.shape[1] - 1, n, b)
    base = (np.arange(n) * b)[None, :]
    idx = np.concatenate([base.ravel(), (base + cols.argmin(axis=2)).ravel(), (base + cols.argmax(axis=2)).ravel(), [N - 1]])
    return d[np.unique(np.minimum(idx, N - 1))]


def _data(out: Path, sc: dict, data: dict | None) -> np.ndarray:
    """The scenario's samples (t, r, y, u, ...): from memory when the compile passes them, else its CSV."""
    if data is not None and sc["name"] in data:
        return data[sc["name"]]
    return _thin(_load_csv(out / sc["csv"]))


def _limits(cert, sc_name):
    out = {}
    for sc in cert["verification"]["scenarios"]:
        if sc["name"] == sc_name:
            for r in sc["requirements"]:
                out.setdefault(r["name"], r["limit"])
    return out


def _panels(cert) -> list:
    """The certificate's scenario runs by scenario, one panel each: (the first plant's run, the other plants' runs).

    A spec with several plants (design members, a shared design) runs each scenario on each of them, named
    ``scenario@plant``; their curves share the scenario's panel (the first plant's drawn with its bounds), so
    the figure has a panel per scenario, not per run (a robust spec's 55 panels took half its compile).
    """
    groups: dict = {}
    for sc in cert["verification"]["scenarios"]:
        groups.setdefault(_scenario_of(sc), []).append(sc)
    return [(runs[0], runs[1:]) for runs in groups.values()]


def _scenario_of(sc) -> str:
    """The scenario a run belongs to: its name without the ``@plant`` a multi-plant spec's runs carry."""
    suffix = "@" + str(sc.get("plant", ""))
    return sc["name"][:-len(suffix)] if sc.get("plant") and sc["name"].endswith(suffix) else sc["name"]


def _title(first, others) -> str:
    if not others:
        return f"{first['name']}  ({'PASS' if first['passed'] else 'FAIL'})"
    runs = (first,) + tuple(others)
    n_pass = sum(bool(sc["passed"]) for sc in runs)
    return f"{_scenario_of(first)}  ({'PASS' if n_pass == len(runs) else 'FAIL'} on {n_pass}/{len(runs)} plants)"


def _step_plot(cert, out: Path, unit: str, band_pct: float, data=None):
    panels = _panels(cert)
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.6 * len(panels)), squeeze=False)
    for ax, (sc, others) in zip(axes[:, 0], panels):
        for o in others:
            d = _data(out, o, data)
            ax.plot(d[:, 0], d[:, 2], color="0.65", lw=0.7, label="output, the other plants")
        d = _data(out, sc, data)
        t, r, y = d[:, 0], d[:, 1], d[:, 2]
        ax.plot(t, r, "k--", lw=1, label="reference")
        ax.plot(t, y, "C0", lw=1.4, label="output" if not others else f"output, {sc.get('plant', 'nominal')}")
        lim = _limits(cert, sc["name"])
        for st in sc["metrics"]["steps"]:
            t0, a, b = st["at_s"], st["from"], st["to"]
            size = b - a
            t_end = t0 + st["window_s"]
            if "overshoot" in lim:
                ax.hlines(a + size * (1 + lim["overshoot"] / 100), t0, t_end, colors="C3", linestyles=":",
                          label="overshoot bound")
            if "settling_time" in lim:
                ts = t0 + lim["settling_time"]
                lo, hi = sorted((b - abs(size) * band_pct / 100, b + abs(size) * band_pct / 100))
                ax.fill_between([ts, t_end], lo, hi, color="C2", alpha=0.2, label=f"{band_pct:g} % band after t_s,max")
                ax.axvline(ts, color="C2", lw=0.8, ls="--")
            if "rise_time" in lim:
                tr = t0 + lim["rise_time"]
                ax.plot([tr], [a + 0.9 * size], marker="v" if size > 0 else "^", color="C1", ls="none",
                        label="90 % by t_r,max")
            ax.axvline(t0, color="0.6", lw=0.6)
        ax.set_title(_title(sc, others), fontsize=9, y=1.0)  # a fixed place: no bounding boxes measured to place it
        ax.set_ylabel(f"output ({unit})")
        ax.grid(alpha=0.3)
        _sparse_ticks(ax)
    # one legend, on the first panel, for every kind of line of every panel (a legend per panel cost a
    # fifth of the drawing time and repeated the same entries)
    uniq = {}
    for ax in axes[:, 0]:
        h, lab = ax.get_legend_handles_labels()
        for k, v in zip(lab, h):
            uniq.setdefault(k, v)
    axes[0, 0].legend(uniq.values(), uniq.keys(), fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("time (s)")
    _layout(fig, len(panels))
    return _png(fig)


def _png(fig) -> bytes:
    """The figure as PNG bytes (so a worker can draw and the client write)."""
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def _sparse_ticks(ax) -> None:
    """At most about 5 time ticks and 4 value ticks: each tick is a line and a text to lay out and draw."""
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.yaxis.set_major_locator(MaxNLocator(4))


def _layout(fig, rows: int) -> None:
    """Fixed margins instead of tight_layout (which measured every tick label and took most of the drawing time)."""
    h = fig.get_figheight()
    fig.subplots_adjust(left=0.11, right=0.97, top=1 - 0.35 / h, bottom=0.5 / h, hspace=0.55 * rows / max(rows, 1))


def _control_plot(cert, out: Path, data=None):
    panels = _panels(cert)
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.2 * len(panels)), squeeze=False)
    umin, umax = cert["actuator"]["min_V"], cert["actuator"]["max_V"]
    for ax, (sc, others) in zip(axes[:, 0], panels):
        for o in others:
            d = _data(out, o, data)
            ax.plot(d[:, 0], d[:, 3], color="0.65", lw=0.7, label="applied voltage, the other plants")
        d = _data(out, sc, data)
        ax.plot(d[:, 0], d[:, 3], "C4", lw=1.2,
                label="applied voltage" if not others else f"applied voltage, {sc.get('plant', 'nominal')}")
        ax.axhline(umax, color="C3", ls="--", lw=0.8, label="saturation limits")
        ax.axhline(umin, color="C3", ls="--", lw=0.8)
        ax.set_ylabel("voltage (V)")
        ax.set_title(sc["name"] if not others else _scenario_of(sc), fontsize=9, y=1.0)
        ax.grid(alpha=0.3)
        _sparse_ticks(ax)
    # the same entries in every panel: once, each once
    h, lab = axes[0, 0].get_legend_handles_labels()
    uniq = dict(zip(lab, h))
    axes[0, 0].legend(uniq.values(), uniq.keys(), fontsize=7)
    axes[-1, 0].set_xlabel("time (s)")
    _layout(fig, len(panels))
    return _png(fig)


def _loop(cert, plant):
    c = cert["controller"]
    num = np.polymul(c["num"], plant.num)
    den = np.polymul(c["den"], plant.den)
    f = frequency_grid(plant.Ts, num, den, n=3000, f_min=1e-3)
    return f, loop_response(num, den, f, plant.Ts)


def wrapped_phase_deg(L: np.ndarray) -> np.ndarray:
    """Phase of a frequency response in degrees, wrapped to (-360, 0]; NaN where it wraps, so no line joins the jump.

    A loop gain's phase is read against -180 deg (the point -1): in (-360, 0] every phase
    crossover sits at -180 deg and a lagging loop never shows as +175 deg.
    """
    deg = np.degrees(np.unwrap(np.angle(np.asarray(L))))
    w = deg - 360.0 * np.ceil(deg / 360.0)
    w = np.where(w <= -360.0, w + 360.0, w)  # ceil's rounding at exact multiples
    out = w.astype(float)
    jump = np.flatnonzero(np.abs(np.diff(w)) > 180.0)
    out[jump] = np.nan  # break the line before each wrap
    return out


def _bode_plot(cert, plant, out: Path):
    f, L = _loop(cert, plant)
    fr = cert["verification"]["frequency"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.semilogx(f, 20 * np.log10(np.abs(L)), "C0")
    a1.axhline(0, color="k", lw=0.6)
    _unmodelled_bound(a1, f, L, fr)
    a2.semilogx(f, wrapped_phase_deg(L), "C0")
    a2.set_ylim(-365, 5)
    for ax in (a1, a2):
        if plant.band_hz is not None:
            ax.axvspan(*plant.band_hz, color="C2", alpha=0.12, label="identified band")
        ax.xaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))  # 1-2-5 per decade: a third of the minor ticks
        ax.yaxis.set_major_locator(MaxNLocator(6))
        ax.grid(alpha=0.3, which="both")
    for c in fr["crossovers"]:
        for ax in (a1, a2):
            ax.axvline(c["hz"], color="C3" if c["in_band"] is False else "C1", ls="--", lw=0.8)
        a1.annotate(f"{c['hz']:.3g} Hz\nPM {c['phase_margin_deg']:.1f} deg", (c["hz"], 0), fontsize=7,
                    xytext=(3, 5), textcoords="offset points")
    for p in fr.get("phase_crossovers", []):
        right = p["hz"] > f[-1] / 3  # near Nyquist: write the label to the left so that it stays in the figure
        a2.annotate(f"GM {p['gain_margin_db']:.1f} dB", (p["hz"], -180), fontsize=7, ha="right" if right else "left")
    a2.set_yticks([-360, -270, -180, -90, 0])
    a1.set_ylabel("|L| (dB)")
    a2.set_ylabel("phase of L (deg)")
    a2.set_xlabel("frequency (Hz)")
    if plant.band_hz is not None or "unmodelled_dynamics_weight" in fr:  # no labelled artist, no legend
        a1.legend(fontsize=7)
    a1.set_title("loop L = C G: every gain crossover marked (red: outside the identified band)", fontsize=9)
    fig.subplots_adjust(left=0.11, right=0.97, top=0.94, bottom=0.09, hspace=0.12)
    return _png(fig)


def _unmodelled_bound(ax, f, L, fr) -> None:
    """|T| against 1/|W| (dB) when the spec asks unmodelled_dynamics: robust stability is |T| below 1/|W| everywhere."""
    w = fr.get("unmodelled_dynamics_weight")
    if not w:
        return
    from ..analysis.peaks import UnmodelledDynamics
    W = UnmodelledDynamics(w["in_band_pct"] / 100, w["beyond_pct"] / 100, w["from"]).magnitude(f, w["band_top_hz"])
    with np.errstate(all="ignore"):
        T = np.abs(L / (1 + L))
    ax.semilogx(f, 20 * np.log10(T), "C4", lw=1.0, label="|T| = |L/(1+L)|")
    ax.semilogx(f, -20 * np.log10(W), "C3", ls=":", lw=1.2, label="1/|W| (unmodelled dynamics)")


def _nyquist_plot(cert, plant, out: Path):
    f, L = _loop(cert, plant)
    fig, ax = plt.subplots(figsize=(6, 6))
    th = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(th), np.sin(th), color="0.7", lw=0.8, label="|L| = 1")
    pm = None
    for r in cert["verification"]["frequency"]["requirements"]:
        if r["name"] == "phase_margin":
            pm = r["limit"]
    if pm:
        a = np.radians(np.linspace(180 - pm, 180 + pm, 100))
        ax.plot(np.cos(a), np.sin(a), color="C3", lw=3, alpha=0.5, label=f"within {pm:g} deg of -1")
    m = np.abs(L) < 10
    ax.plot(L.real[m], L.imag[m], "C0", lw=1.2, label="L(e^{j 2 pi f Ts}), |L| < 10")
    ax.plot(L.real[m], -L.imag[m], "C0", lw=0.6, alpha=0.4)
    ax.plot([-1], [0], "r+", ms=12)
    ax.set_xlim(-3, 3)
    ax.set_ylim(-3, 3)
    ax.set_aspect("equal")
    ax.set_xlabel("Re L (dimensionless)")
    ax.set_ylabel("Im L (dimensionless)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.subplots_adjust(left=0.13, right=0.97, top=0.97, bottom=0.09)
    return _png(fig)


def render_plots(cert: dict, plant, trajectories: list | None = None, out: Path | None = None) -> dict:
    """The figures of a compiled spec as PNG bytes: step.png, control.png, bode.png, nyquist.png.

    ``trajectories`` (per scenario, in the certificate's order: dicts of t, r, y, u arrays) are
    used when given; otherwise the scenario CSVs in ``out`` are read.
    """
    data = None
    if trajectories is not None:
        data = {sc["name"]: _thin(np.column_stack([tr["t"], tr["r"], tr["y"], tr["u"]]))
                for sc, tr in zip(cert["verification"]["scenarios"], trajectories)}
    band = 5.0
    for sc in cert["verification"]["scenarios"]:
        for r in sc["requirements"]:
            if r["name"] == "settling_time" and "band" in r.get("detail", ""):
                try:
                    band = float(r["detail"].split(";")[-1].strip().split(" ")[0])
                except ValueError:
                    pass
    return {"step.png": _step_plot(cert, out, plant.output_unit, band, data),
            "control.png": _control_plot(cert, out, data),
            "bode.png": _bode_plot(cert, plant, out), "nyquist.png": _nyquist_plot(cert, plant, out)}


def bode_overlay(loops: list, band_hz=None, title: str = "") -> bytes:
    """Loop gain L = C G of several designs of one plant on one Bode plot, as PNG bytes.

    Parameters
    ----------
    loops : list of (str, array_like, array_like, array_like, array_like, float)
        Per design: label, controller numerator and denominator, plant numerator and denominator (descending
        powers of z), sampling period Ts in s.
    band_hz : (float, float), optional
        The plant's identified band, Hz (shaded).
    title : str
        Figure title.
    """
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for i, (label, cn, cd, pn, pd, Ts) in enumerate(loops):
        num, den = np.polymul(cn, pn), np.polymul(cd, pd)
        f = frequency_grid(Ts, num, den, n=800, f_min=1e-3)  # coarser than a spec's own: several curves, one figure
        L = loop_response(num, den, f, Ts)
        a1.semilogx(f, 20 * np.log10(np.abs(L)), f"C{i % 10}", lw=1.2, label=label)
        a2.semilogx(f, wrapped_phase_deg(L), f"C{i % 10}", lw=1.2)
    a1.axhline(0, color="k", lw=0.6)
    a2.axhline(-180, color="k", lw=0.6)
    a2.set_ylim(-365, 5)
    a2.set_yticks([-360, -270, -180, -90, 0])
    for ax in (a1, a2):
        if band_hz is not None:
            ax.axvspan(*band_hz, color="C2", alpha=0.08)
        ax.xaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
        ax.grid(alpha=0.3, which="both")
    a1.yaxis.set_major_locator(MaxNLocator(6))
    a1.set_ylabel("|L| (dB)")
    a2.set_ylabel("phase of L (deg)")
    a2.set_xlabel("frequency (Hz)")
    a1.legend(fontsize=7, loc="lower left")
    a1.set_title(title or "loop L = C G of each design", fontsize=9)
    fig.subplots_adjust(left=0.11, right=0.97, top=0.94, bottom=0.09, hspace=0.12)
    return _png(fig)


def step_overlay(curves: list, unit: str, title: str = "") -> bytes:
    """Output and applied voltage of several designs of one plant on the same axes, as PNG bytes.

    Parameters
    ----------
    curves : list of (str, ndarray, ndarray, ndarray, ndarray)
        Per design: label, time t (s), reference r and output y (``unit``), applied voltage u (V).
    unit : str
        The output's unit.
    title : str
        Figure title (which scenario is drawn).
    """
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    drawn_r = set()
    for i, (label, t, r, y, u) in enumerate(curves):
        # thinned as the per-spec plots are (peaks kept): every design's full signals would dominate the drawing
        t, r, y, u = _thin(np.column_stack([t, r, y, u]), 400).T
        key = (len(t), float(t[-1]), float(np.max(r)), float(np.min(r)))
        if key not in drawn_r:  # one reference line per distinct reference
            a1.plot(t, r, "k--", lw=0.8, label="reference" if not drawn_r else None)
            drawn_r.add(key)
        a1.plot(t, y, f"C{i % 10}", lw=1.2, label=label)
        a2.plot(t, u, f"C{i % 10}", lw=1.0)
    a1.set_ylabel(f"output ({unit})")
    a2.set_ylabel("voltage (V)")
    a2.set_xlabel("time (s)")
    for ax in (a1, a2):
        ax.grid(alpha=0.3)
        _sparse_ticks(ax)
    a1.legend(fontsize=7, loc="best")
    a1.set_title(title, fontsize=9)
    fig.subplots_adjust(left=0.11, right=0.97, top=0.94, bottom=0.1, hspace=0.12)
    return _png(fig)


def sequence_plot(path: Path, fingers: list) -> None:
    """Position, force and voltage of every finger of a gripper sequence, force-control spans shaded.

    ``fingers``: (name, object_at, position unit, force unit, FingerTrajectory) per finger.
    """
    fig, axes = plt.subplots(3, len(fingers), figsize=(4.2 * len(fingers), 7.5), sharex=True, squeeze=False)
    for j, (name, object_at, punit, funit, tr) in enumerate(fingers):
        a, b, c = axes[:, j]
        a.plot(tr.t, tr.r_position, "k--", lw=0.8, label="reference")
        a.plot(tr.t, tr.position, lw=1.2, label="tip")
        a.plot(tr.t, tr.free_deflection, lw=0.8, alpha=0.6, label="free deflection")
        a.axhline(object_at, color="gray", lw=0.6)
        a.set_title(name)
        a.set_ylabel(f"position, {punit}")
        scale, shown = (1e3, "mN") if funit == "N" else (1.0, funit)
        b.plot(tr.t, tr.r_force * scale, "k--", lw=0.8)
        b.plot(tr.t, tr.force * scale, lw=1.2)
        b.set_ylabel(f"force, {shown}")
        c.plot(tr.t, tr.u, lw=1.0)
        c.set_ylabel("voltage, V")
        c.set_xlabel("time, s")
        for ax in (a, b, c):
            ax.fill_between(tr.t, 0, 1, where=tr.mode == 1, transform=ax.get_xaxis_transform(), alpha=0.08,
                            color="tab:orange", lw=0)
            ax.grid(alpha=0.3)
        a.legend(fontsize=7, loc="lower right")
    fig.subplots_adjust(left=0.07, right=0.98, top=0.95, bottom=0.07, wspace=0.3, hspace=0.12)  # fixed: see _layout
    fig.savefig(path, dpi=110)
    plt.close(fig)


def position_sequence_plot(path: Path, fingers: list, hold: tuple) -> None:
    """Reference, tip position and voltage of every finger of a position-only sequence, the hold shaded.

    ``fingers``: (finger name, plant name, output unit, trajectory with t, r, y, u) per finger;
    ``hold``: (grasp_at, release_at), s.
    """
    fig, axes = plt.subplots(2, len(fingers), figsize=(4.2 * len(fingers), 5.5), sharex=True, squeeze=False)
    for j, (name, plant_name, unit, tr) in enumerate(fingers):
        a, b = axes[:, j]
        a.plot(tr.t, tr.r, "k--", lw=0.8, label="reference")
        a.plot(tr.t, tr.y, lw=1.2, label="tip")
        a.set_title(f"{name} ({plant_name})", fontsize=9)
        a.set_ylabel(f"position, {unit}")
        b.plot(tr.t, tr.u, lw=1.0)
        b.set_ylabel("voltage, V")
        b.set_xlabel("time, s")
        for ax in (a, b):
            ax.axvspan(*hold, alpha=0.08, color="tab:orange", lw=0)
            ax.grid(alpha=0.3)
        a.legend(fontsize=7, loc="upper right")
    fig.subplots_adjust(left=0.07, right=0.98, top=0.94, bottom=0.09, wspace=0.3, hspace=0.12)
    fig.savefig(path, dpi=110)
    plt.close(fig)
