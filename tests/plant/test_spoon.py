"""The spoon-tip models of eq. (6-4) with the controllers of (6-5): the published pairs pinned, the finger-3 variant.

Every number is measured twice: by `synth analyze` (the tool's loop analysis) and by
python-control with a dense frequency grid of its own (nothing shared with synth but the
coefficients). K. S. Yun, dissertation, Texas A&M, 2006, eqs. (6-4) and (6-5).
"""
import json

import control as ct
import numpy as np
import pytest

from synth.cli import main
from synth.plant.library import list_plants, load_plant

TS = 0.004
# eq. (6-5): C(z) = (b1 z + b0) / (z - 1)
C65 = {"ipmc1-position-spoon": [0.00057, 0.001049], "ipmc2-position-spoon": [0.001114, 0.00205],
       "ipmc3-position-spoon": [0.0009667, 0.001779], "ipmc3-position-spoon-signfix": [0.0009667, 0.001779]}
# eq. (6-4) as printed (the variant differs in the sign of G_3p's constant numerator term only)
PRINTED = {
    "ipmc1-position-spoon": ([385, -1205, 1258, -437.6], [1, -2.076, 1.702, -0.5304, 0.04236]),
    "ipmc2-position-spoon": ([-90.53, 270.1, -268.7, 89.17], [1, -2.202, 1.994, -0.9434, 0.1611]),
    "ipmc3-position-spoon": ([451.1, -1340, 1327, 437.8], [1, -1.045, -0.2556, 0.8711, -0.5366]),
}
# measured: (stable, max |closed-loop pole|, [(crossover Hz, PM deg), ...], smallest |PM|, its Hz, Ms, DC gain)
PINNED = {
    "ipmc1-position-spoon": (True, 0.99539, [(0.1874, 90.71), (15.043, -60.20), (44.676, 60.07)], 60.07, 44.676,
                             2.326, 2.899),
    "ipmc2-position-spoon": (True, 0.98895, [(0.4691, 60.01)], 60.01, 0.4691, 2.042, 4.124),
    "ipmc3-position-spoon": (False, 1.55102, [(71.338, 11.19), (115.83, -84.86)], 11.19, 71.338, 8.014, 2.584e4),
    "ipmc3-position-spoon-signfix": (True, 0.98625, [(0.7914, 53.58), (24.190, -149.69), (56.826, 60.07),
                                                     (111.83, -61.12)], 53.58, 0.7914, 3.045, 8.850),
}


def _analyze(capsys, plant):
    num = " ".join(map(str, C65[plant]))
    code = main(["analyze", plant, "--num", num, "--den", "1 -1", "--json"])
    assert code == 0
    return json.loads(capsys.readouterr().out)


def _python_control(plant):
    """Closed-loop poles, every gain crossover with its phase margin, and Ms, by python-control and numpy alone."""
    num, den = PRINTED.get(plant, PRINTED["ipmc3-position-spoon"])
    if plant.endswith("signfix"):
        num = num[:-1] + [-num[-1]]
    L = ct.tf(C65[plant], [1, -1], TS) * ct.tf(num, den, TS)
    poles = ct.feedback(L, 1).poles()
    w = np.linspace(1e-4, np.pi / TS, 400_001)  # rad/s, up to Nyquist
    Lw = L(np.exp(1j * w * TS))
    m = np.abs(Lw)
    cross = []
    for i in np.flatnonzero(np.diff(np.sign(m - 1.0)) != 0):
        wc = w[i] + (1 - m[i]) * (w[i + 1] - w[i]) / (m[i + 1] - m[i])
        pm = (np.angle(L(np.exp(1j * wc * TS)), deg=True) + 360.0) % 360.0 - 180.0
        cross.append((wc / (2 * np.pi), pm))
    return poles, cross, float(np.max(1.0 / np.abs(1.0 + Lw))), float(ct.dcgain(ct.tf(num, den, TS)))


@pytest.mark.parametrize("plant", sorted(PINNED))
def test_published_pairs_pinned_by_synth_and_by_python_control(plant, capsys):
    stable, rho, crossings, pm_min, pm_hz, ms, dc = PINNED[plant]
    a = _analyze(capsys, plant)
    assert a["stable"] is stable
    assert max(abs(complex(*p)) for p in a["closed_loop_poles"]) == pytest.approx(rho, abs=2e-5)
    assert [(c["hz"], c["phase_margin_deg"]) for c in a["crossovers"]] == [
        (pytest.approx(f, rel=2e-4), pytest.approx(p, abs=0.01)) for f, p in crossings]
    assert not any(c["in_band"] for c in a["crossovers"][1:])  # every crossover but the first lies above 1 Hz
    assert a["phase_margin_deg"] == pytest.approx(pm_min, abs=0.01)
    assert a["gain_crossover_hz"] == pytest.approx(pm_hz, rel=2e-4)
    assert a["peak_sensitivity"] == pytest.approx(ms, abs=2e-3)
    assert load_plant(plant).dc_gain == pytest.approx(dc, rel=1e-3)

    poles, cross, ms_pc, dc_pc = _python_control(plant)
    assert bool(np.max(np.abs(poles)) < 1) is stable
    assert np.max(np.abs(poles)) == pytest.approx(rho, abs=2e-5)
    assert cross == [(pytest.approx(f, rel=2e-4), pytest.approx(p, abs=0.01)) for f, p in crossings]
    assert min(abs(p) for _, p in cross) == pytest.approx(pm_min, abs=0.01)
    assert ms_pc == pytest.approx(ms, abs=2e-3)
    assert dc_pc == pytest.approx(dc, rel=1e-3)


def test_sign_flip_variant_differs_in_one_sign_and_is_documented():
    printed, variant = load_plant("ipmc3-position-spoon"), load_plant("ipmc3-position-spoon-signfix")
    assert printed.num[-1] == pytest.approx(437.8) and variant.num[-1] == pytest.approx(-437.8)
    assert np.array_equal(printed.num[:-1], variant.num[:-1]) and np.array_equal(printed.den, variant.den)
    assert printed.dc_gain == pytest.approx(2.58e4, rel=0.01) and variant.dc_gain == pytest.approx(8.85, rel=1e-3)
    notes = " ".join(variant.notes)
    assert "For the flip" in notes and "Against the flip" in notes
    assert any("signfix" in n for n in printed.notes)  # the printed model points at its variant
    # the flip puts the zeros next to z = 1, as for fingers 1 and 2; printed, two sit at |z| = 1.94
    for name in ("ipmc1-position-spoon", "ipmc2-position-spoon", "ipmc3-position-spoon-signfix"):
        assert np.all(np.abs(load_plant(name).zeros() - 1.0) < 0.2), name
    assert np.max(np.abs(printed.zeros())) == pytest.approx(1.942, abs=1e-3)


def test_the_three_controllers_of_6_5_share_one_zero():
    zeros = [-b0 / b1 for b1, b0 in (C65[p] for p in ("ipmc1-position-spoon", "ipmc2-position-spoon",
                                                      "ipmc3-position-spoon"))]
    assert np.ptp(zeros) < 5e-4 and zeros[0] == pytest.approx(-1.840, abs=1e-3)


def test_output_unit_is_an_assumption_stated_in_every_spoon_plant():
    for name in ("ipmc1-position-spoon", "ipmc2-position-spoon", "ipmc3-position-spoon",
                 "ipmc3-position-spoon-signfix"):
        p = load_plant(name)
        assert p.output_unit == "mm" and p.output_unit_assumed
        assert any("ASSUMED mm" in n for n in p.notes), name


def test_synth_plants_lists_the_printed_model_and_the_variant(capsys):
    assert {"ipmc3-position-spoon", "ipmc3-position-spoon-signfix"} <= set(list_plants())
    assert main(["plants"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0] for line in out.splitlines() if line and not line.startswith(" ")}
    assert {"ipmc3-position-spoon", "ipmc3-position-spoon-signfix"} <= rows
    assert main(["plants", "ipmc3-position-spoon-signfix"]) == 0
    out = capsys.readouterr().out
    assert "DC 8.85" in out and "Against the flip" in out
