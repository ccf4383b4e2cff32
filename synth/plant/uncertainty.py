"""Sampled uncertainty sets around an identified model: gain, pole radius, time constants, rounding, intervals.

Every member is a :class:`~synth.plant.model.Plant` (same sample time, unit and band as
the model it perturbs) named ``<plant>~<kind>[i]``, drawn from a seeded generator, so a
set is reproducible from (plant, kind, amount or digits, samples, seed) alone and
a member can be rebuilt on any machine.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..errors import InputError
from .checks import interval_members
from .model import DiscreteTF, c2d

__all__ = ["perturbed_plants", "corner_plants", "rounding_half_unit", "member_dc_gain", "STREAMS", "zpk_parameters",
           "zpk_from_parameters"]

# independent random streams of one seed: members that join synthesis are never the members verification
# counts (numpy SeedSequence children 0 and 1 of the seed)
STREAMS = {"verification": 0, "design": 1}

MAX_POLE_RADIUS = 0.9999  # a radius perturbation is clipped below the unit circle


MIN_UNSTABLE_RADIUS = 1.0001  # ... and an unstable pole stays outside it


def low_frequency_gain(num, den) -> float:
    """G(1) with the poles at z = 1 taken out: the DC gain, or an integrating plant's velocity gain."""
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    m = 0
    while len(den) > 1 and abs(np.polyval(den, 1.0)) <= 1e-10 * np.sum(np.abs(den)):
        den, _ = np.polydiv(den, [1.0, -1.0])
        m += 1
    return float(np.polyval(num, 1.0) / np.polyval(den, 1.0))


def _radius_scaled(plant, f: float) -> DiscreteTF:
    """Every pole's radius times ``f``, the low-frequency gain kept.

    Stable poles stay inside the unit circle (clipped at :data:`MAX_POLE_RADIUS`), poles at
    z = 1 are structural (an integrator stays an integrator) and are left where they are, and
    unstable poles stay unstable (kept at or beyond :data:`MIN_UNSTABLE_RADIUS`).
    """
    p = np.asarray(plant.poles(), complex)
    r = np.abs(p)
    at_one = np.abs(p - 1.0) <= 1e-6
    new_r = np.where(r < 1, np.minimum(r * f, MAX_POLE_RADIUS), np.maximum(r * f, MIN_UNSTABLE_RADIUS))
    p = np.where(at_one | (r == 0), p, p / np.where(r > 0, r, 1) * new_r)
    den = np.real(np.poly(p)) * plant.den[0]
    num = plant.num * low_frequency_gain(plant.num, plant.den) / low_frequency_gain(plant.num, den)
    return DiscreteTF(num, den, plant.Ts)


def _time_constants_scaled(plant, f: float) -> DiscreteTF:
    """Every pole's continuous-time time constant times ``f``, the low-frequency gain kept.

    A pole z = exp(s Ts) moves to exp(s Ts / f): a real pole's time constant -1/s and a complex
    pair's 1/omega_n are scaled by ``f`` with the damping ratio kept; an unstable pole stays
    unstable. Poles at z = 1 (integrators) and at z = 0 (pure delays) are structural and stay; a
    pole on the negative real axis has no continuous-time counterpart (it is a sampling artefact)
    and stays too.
    """
    p = np.asarray(plant.poles(), complex)
    keep = (np.abs(p - 1.0) <= 1e-6) | (np.abs(p) <= 1e-12) | ((np.abs(p.imag) <= 1e-12) & (p.real < 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        moved = np.exp(np.log(np.where(keep, 1.0, p)) / f)
    p = np.where(keep, p, moved)
    den = np.real(np.poly(p)) * plant.den[0]
    num = plant.num * low_frequency_gain(plant.num, plant.den) / low_frequency_gain(plant.num, den)
    return DiscreteTF(num, den, plant.Ts)


def rounding_half_unit(c: np.ndarray, digits: int) -> np.ndarray:
    """Half a unit in the ``digits``-th significant digit of each coefficient (0 for exact zeros)."""
    c = np.asarray(c, float)
    out = np.zeros_like(c)
    nz = c != 0
    out[nz] = 0.5 * 10.0 ** (np.floor(np.log10(np.abs(c[nz]))) - digits + 1)
    return out


def zpk_parameters(zeros, poles, gain) -> tuple[np.ndarray, list]:
    """The printed numbers of a pole/zero table, in the order a rounding set draws them.

    Zeros, then poles, in the published order: a real root is one number; a complex root is
    two, its real and imaginary parts, and the conjugate listed after it (the first later
    root equal to its conjugate) is no number of its own: it stays the conjugate. Then the
    gain. An unpaired complex root is two numbers like any other.

    Returns
    -------
    values : ndarray
        The printed numbers (dimensionless; the gain in output unit per V).
    layout : list of tuple
        ``("zero" | "pole", index, "re" | "im")`` or ``("gain",)`` per number, and
        ``("zero" | "pole", index, "conj", of_index)`` for each conjugate that follows its partner.
    """
    values, layout = [], []
    for what, roots in (("zero", list(zeros)), ("pole", list(poles))):
        partner: dict = {}
        for i, r in enumerate(roots):
            if i in partner:
                layout.append((what, i, "conj", partner[i]))
                continue
            values.append(r.real)
            layout.append((what, i, "re"))
            if r.imag != 0:
                values.append(r.imag)
                layout.append((what, i, "im"))
                j = next((k for k in range(i + 1, len(roots)) if k not in partner and roots[k] == r.conjugate()), None)
                if j is not None:
                    partner[j] = i
    values.append(float(gain))
    layout.append(("gain",))
    return np.asarray(values, float), layout


def zpk_from_parameters(values, layout, n_zeros: int, n_poles: int) -> tuple[list, list, float]:
    """Zeros, poles and gain from the numbers :func:`zpk_parameters` lists (perturbed or not)."""
    roots = {"zero": [0j] * n_zeros, "pole": [0j] * n_poles}
    gain = 0.0
    it = iter(values)
    for entry in layout:
        if entry[0] == "gain":
            gain = float(next(it))
        elif entry[2] == "re":
            roots[entry[0]][entry[1]] = complex(next(it), 0.0)
        elif entry[2] == "im":
            roots[entry[0]][entry[1]] += 1j * next(it)
    for entry in layout:  # conjugates last: their partner is complete by now
        if entry[0] != "gain" and entry[2] == "conj":
            roots[entry[0]][entry[1]] = roots[entry[0]][entry[3]].conjugate()
    return roots["zero"], roots["pole"], gain


def _rounded_zpk(plant, table: tuple, u: np.ndarray, digits: int) -> DiscreteTF:
    """A rounding member of a plant used in its pole/zero form: every printed number moved by u times its half unit.

    ``u`` holds one number in [-1, 1) per entry of :func:`zpk_parameters`; the input dead time
    is kept (z^-N).
    """
    zeros, poles, gain = table
    values, layout = zpk_parameters(zeros, poles, gain)
    moved = values + u * rounding_half_unit(values, digits)
    z, p, k = zpk_from_parameters(moved, layout, len(zeros), len(poles))
    num = k * np.real(np.poly(z)) if z else np.array([k])
    den = np.concatenate([np.real(np.poly(p)), np.zeros(plant.input_delay_samples)])
    return DiscreteTF(np.asarray(num, float), den, plant.Ts)


def perturbed_plants(plant, kind: str, n: int, seed: int, amount: float | None = None,
                     digits: int | None = None, stream: str = "verification", form: str | None = None) -> list:
    """Members of an uncertainty set around ``plant``.

    Parameters
    ----------
    plant : Plant
        The model to perturb (for ``interval``: a plant with an interval form).
    kind : {"gain", "pole_radius", "rounding", "interval"}
        ``gain``: numerator times a factor uniform in [1 - amount, 1 + amount];
        ``pole_radius``: every pole's radius times such a factor (clipped below 1), numerator
        rescaled so the DC gain is kept; ``time_constant``: every pole's continuous-time time
        constant times such a factor (complex pairs by their natural frequency), DC gain kept;
        ``rounding``: the printed numbers of the form the plant file uses, each uniform
        within half a unit of its ``digits``-th significant digit: for ``zpk`` every zero, pole
        (real and imaginary parts; conjugate pairs stay pairs) and the gain, one draw per number
        of :func:`zpk_parameters` in its order; for the other forms every numerator and
        denominator coefficient (except the monic leading 1) of the discrete model;
        ``interval``: coefficients uniform in the plant's
        continuous coefficient boxes, discretised with the plant file's method.
    n : int
        Number of members.
    seed : int
        Seed of numpy's default generator.
    amount : float, optional
        Fraction (0.2 for +/-20 %), for gain and pole_radius.
    digits : int, optional
        Significant digits, for rounding.
    stream : {"verification", "design"}
        Which independent stream of ``seed`` to draw from (see :data:`STREAMS`); design
        members are named ``...[dK]``.
    form : {"tf", "zpk"}, optional
        For rounding: which printed form's digits to round (default: the form the plant file
        uses). ``zpk`` draws from the file's pole/zero table even when the file uses ``tf``; ``tf``
        only on a plant that uses its tf form.

    Returns
    -------
    list of Plant
    """
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(STREAMS[stream],)))
    tagk = "d" if stream == "design" else ""
    out = []
    if kind == "interval":
        if plant.interval is None:
            raise InputError(f"plant {plant.name!r} has no interval form to sample")
        num_b, den_b, method, delay = plant.interval
        nums, dens = interval_members(num_b, den_b, n, seed, rng=rng)
        for i in range(n):
            G = c2d(nums[i], dens[i], plant.Ts, method)
            if delay:
                G = DiscreteTF(G.num, np.concatenate([G.den, np.zeros(delay)]), G.Ts)
            out.append(replace(plant, tf=G, name=f"{plant.name}~interval[{tagk}{i}]", checks=(), zpk=None, zpk_table=None))
        return out
    if kind in ("gain", "pole_radius", "time_constant") and (amount is None or not 0 < amount < 1):
        raise InputError(f"a {kind} perturbation needs an amount between 0 and 100 %")
    if kind == "rounding" and (digits is None or digits < 1):
        raise InputError("a rounding perturbation needs digits >= 1")
    if kind == "rounding" and plant.form_used == "ct_interval_tf":
        raise InputError(f"plant {plant.name!r} uses its ct_interval_tf form, whose printed numbers are coefficient "
                         "bounds, not coefficients: there are no digits to round (sample the boxes: interval)")
    table = None
    if kind == "rounding" and (form or plant.form_used) == "zpk":
        table = plant.zpk if plant.zpk is not None else plant.zpk_table
        if table is None:
            raise InputError(f"plant {plant.name!r} prints no pole/zero table to round (form: zpk)")
    num0, den0 = plant.num, plant.den
    if kind == "rounding" and form == "tf" and plant.form_used != "tf":
        raise InputError(f"plant {plant.name!r} uses its {plant.form_used} form: rounding the digits of its tf form "
                         "is not supported (the default rounds the form it uses)")
    for i in range(n):
        if kind == "gain":
            f = rng.uniform(1 - amount, 1 + amount)
            G = DiscreteTF(num0 * f, den0, plant.Ts)
            tag = f"x{f:.4f}"
        elif kind == "pole_radius":
            f = rng.uniform(1 - amount, 1 + amount)
            G = _radius_scaled(plant, f)
            tag = f"x{f:.4f}"
        elif kind == "time_constant":
            f = rng.uniform(1 - amount, 1 + amount)
            G = _time_constants_scaled(plant, f)
            tag = f"x{f:.4f}"
        elif kind == "rounding" and table is not None:
            G = _rounded_zpk(plant, table, rng.uniform(-1, 1, len(zpk_parameters(*table)[0])), digits)
            tag = ""
        elif kind == "rounding":
            hn = rounding_half_unit(num0, digits)
            hd = rounding_half_unit(den0, digits)
            hd[0] = 0.0  # the monic leading coefficient is exact
            num = num0 + rng.uniform(-1, 1, num0.shape) * hn
            den = den0 + rng.uniform(-1, 1, den0.shape) * hd
            G = DiscreteTF(num, den, plant.Ts)
            tag = ""
        else:
            raise InputError(f"unknown perturbation {kind!r}; expected gain, pole_radius, time_constant, rounding or "
                             "interval")
        out.append(replace(plant, tf=G, name=f"{plant.name}~{kind}[{tagk}{i}]{tag}", checks=(), zpk=None,
                           zpk_table=None))
    return out


def corner_plants(plant, kind: str, amount: float) -> list:
    """The two extreme members of a ``gain``, ``pole_radius`` or ``time_constant`` set: factor 1 - amount and 1 + amount
    (named ``[lo]``/``[hi]``)."""
    out = []
    for tag, f in (("lo", 1.0 - amount), ("hi", 1.0 + amount)):
        if kind == "gain":
            G = DiscreteTF(plant.num * f, plant.den, plant.Ts)
        elif kind == "pole_radius":
            G = _radius_scaled(plant, f)
        elif kind == "time_constant":
            G = _time_constants_scaled(plant, f)
        else:
            raise InputError(f"a {kind} set has no corners")
        out.append(replace(plant, tf=G, name=f"{plant.name}~{kind}[{tag}]x{f:.4f}", checks=(), zpk=None,
                           zpk_table=None))
    return out


def member_dc_gain(plant) -> float:
    """DC gain of a member (inf for a pole at z = 1)."""
    g = plant.dc_gain
    return g if np.isfinite(g) else math.inf
