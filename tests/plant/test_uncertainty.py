"""Sampled uncertainty sets: seeded, inside their definitions."""
import numpy as np
import pytest

from synth.plant.library import load_plant
from synth.plant.uncertainty import perturbed_plants, rounding_half_unit


def test_gain_members_are_seeded_and_scaled():
    p = load_plant("ipmc1-position")
    a = perturbed_plants(p, "gain", 20, seed=3, amount=0.1)
    b = perturbed_plants(p, "gain", 20, seed=3, amount=0.1)
    assert [m.dc_gain for m in a] == [m.dc_gain for m in b]
    assert all(0.9 * p.dc_gain <= m.dc_gain <= 1.1 * p.dc_gain for m in a)
    assert len({round(m.dc_gain, 12) for m in a}) == 20


def test_pole_radius_members_keep_dc_gain_and_move_poles():
    p = load_plant("ipmc2-position")
    r0 = np.sort(np.abs(p.poles()))
    for m in perturbed_plants(p, "pole_radius", 5, seed=1, amount=0.005):
        assert m.dc_gain == pytest.approx(p.dc_gain, rel=1e-9)
        r = np.sort(np.abs(m.poles()))
        f = r / r0
        assert np.allclose(f, f[0], rtol=1e-6) or np.any(r >= 0.9999 - 1e-9)
        assert 0.995 - 1e-12 <= f.min() and f.max() <= 1.005 + 1e-12


def test_rounding_members_stay_within_half_a_unit_of_the_printed_digits():
    assert np.allclose(rounding_half_unit(np.array([1.234, -0.0567, 0.0, 432.1]), 4),
                       [0.0005, 0.000005, 0.0, 0.05])
    p = load_plant("ipmc1-position")
    members = perturbed_plants(p, "rounding", 10, seed=0, digits=4)
    hn, hd = rounding_half_unit(p.num, 4), rounding_half_unit(p.den, 4)
    for m in members:
        assert m.den[0] == 1.0
        assert np.all(np.abs(m.num - p.num) <= hn + 1e-18)
        assert np.all(np.abs(m.den - p.den) <= hd + 1e-18)
    assert any(np.any(m.num != p.num) for m in members)


def test_interval_members_are_discretised_draws_of_the_boxes():
    box = load_plant("ipmc-interval")
    ms = perturbed_plants(box, "interval", 8, seed=2)
    assert len(ms) == 8 and all(m.Ts == box.Ts for m in ms)
    assert len({round(m.dc_gain, 9) for m in ms}) == 8


def test_time_constant_members_scale_every_time_constant_and_keep_the_dc_gain():
    import numpy as np
    from synth.plant.library import load_plant
    from synth.plant.uncertainty import corner_plants, perturbed_plants
    for name in ("ipmc1-position", "ipmc2-force"):
        p = load_plant(name)
        Ts = p.Ts
        base = np.asarray(p.poles(), complex)
        for m in perturbed_plants(p, "time_constant", 5, seed=3, amount=0.2) + corner_plants(p, "time_constant", 0.2):
            moved = np.asarray(m.poles(), complex)
            # the factor from the slowest pole (the name prints it to 4 decimals), then every other pole must agree
            slow, slow_m = max(base.real), max(moved.real)
            f = float(np.log(slow) / np.log(slow_m))
            assert f == pytest.approx(float(m.name.rsplit("x", 1)[1]), abs=5.1e-5) and 0.8 - 1e-9 <= f <= 1.2 + 1e-9
            assert m.dc_gain == pytest.approx(p.dc_gain, rel=1e-9)
            for z in base:
                if abs(z.imag) < 1e-12 and z.real < 0:
                    continue  # no continuous-time counterpart: kept where it is
                s = np.log(z) / Ts
                want = np.exp(s * Ts / f)
                assert np.min(np.abs(moved - want)) < 1e-6 * max(1.0, abs(want)), (name, z, f)
                if abs(s.imag) > 1e-9:  # a complex pair: damping ratio kept, natural frequency / f
                    zeta = -s.real / abs(s)
                    sm = np.log(moved[np.argmin(np.abs(moved - want))]) / Ts
                    assert -sm.real / abs(sm) == pytest.approx(zeta, rel=1e-6)
                    assert abs(sm) == pytest.approx(abs(s) / f, rel=1e-6)


def _checker_sets():
    """The independent checker's uncertainty-set module (it imports nothing of synth), loaded from its file."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "independent" / "uncertainty_sets.py"
    spec = importlib.util.spec_from_file_location("checker_uncertainty_sets", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_rounding_a_pole_zero_table_moves_its_printed_digits_and_keeps_the_dc_gain_sign():
    """ipmc1-force uses its pole/zero table: rounding moves every printed pole, zero (both parts, conjugates
    kept) and the gain within half a unit of the 4th digit, so no member's DC gain changes sign (57 of 100 did
    when the coefficients of the product were rounded); the independent checker rebuilds the same members."""
    from synth.plant.uncertainty import zpk_parameters
    from synth.yamlio import read_yaml
    p = load_plant("ipmc1-force")
    zeros, poles, gain = p.zpk
    vals, _ = zpk_parameters(zeros, poles, gain)
    assert len(vals) == 3 + 2 + 2 + 1  # three real zeros, two real poles, one complex pair, the gain
    half = rounding_half_unit(vals, 4)
    members = perturbed_plants(p, "rounding", 100, seed=0, digits=4)
    assert all(np.sign(m.dc_gain) == np.sign(p.dc_gain) for m in members)
    for m in members[:10]:
        mz, mp = np.roots(m.num), np.roots(m.den)
        for z0, roots in [(z, mz) for z in zeros] + [(q, mp) for q in poles]:
            near = roots[np.argmin(np.abs(roots - z0))]
            assert abs(near.real - z0.real) <= rounding_half_unit(np.array([z0.real]), 4)[0] * (1 + 1e-6)
            assert abs(near.imag - z0.imag) <= max(rounding_half_unit(np.array([z0.imag]), 4)[0], 1e-12) * (1 + 1e-6)
        assert abs(m.num[0] - gain) <= half[-1] * (1 + 1e-12)
        assert np.all(np.isreal(np.poly(mp)))  # the complex pair stayed a conjugate pair: a real polynomial
    chk = _checker_sets()
    from synth.plant.library import plant_library_dir
    doc = read_yaml(plant_library_dir() / "ipmc1-force.yaml", ValueError)
    design = perturbed_plants(p, "rounding", 2, seed=0, digits=4, stream="design")
    for i, m in enumerate(members[:5]):
        assert chk.zpk_rounding_problem(doc, 4, 0, i, False, m.num, m.den) is None
    for i, m in enumerate(design):
        assert chk.zpk_rounding_problem(doc, 4, 0, i, True, m.num, m.den) is None
    assert "not the rounding member" in chk.zpk_rounding_problem(doc, 4, 0, 1, False, members[0].num, members[0].den)


def test_rounding_the_table_of_a_tf_plant_pins_its_dc_gain():
    """ipmc1-position uses its tf (4-22), whose numerator nearly cancels at z = 1: rounding its digits moves the
    DC gain by tens of percent. ``form: zpk`` rounds its printed Table 4-1 instead: every member's DC gain stays
    within 1.5 % of the nominal's, its delay (one sample of computation) kept; the checker rebuilds the same."""
    from synth.plant.library import plant_library_dir, with_input_delay
    from synth.yamlio import read_yaml
    p = with_input_delay(load_plant("ipmc1-position"), 1)
    tf_members = perturbed_plants(p, "rounding", 50, seed=1, digits=4)
    table = perturbed_plants(p, "rounding", 50, seed=1, digits=4, form="zpk")
    ratio_tf = np.array([m.dc_gain / p.dc_gain for m in tf_members])
    ratio_zpk = np.array([m.dc_gain / p.dc_gain for m in table])
    assert np.ptp(ratio_tf) > 0.5
    assert np.all(np.abs(ratio_zpk - 1) < 0.015)
    assert all(m.den[-1] == 0 and m.den[-2] != 0 for m in table)  # z^-1: one trailing zero of den
    with pytest.raises(Exception, match="not supported"):
        perturbed_plants(load_plant("ipmc1-force"), "rounding", 2, seed=1, digits=4, form="tf")
    chk = _checker_sets()
    doc = read_yaml(plant_library_dir() / "ipmc1-position.yaml", ValueError)
    for i, m in enumerate(table[:5]):
        assert chk.zpk_rounding_problem(doc, 4, 1, i, False, m.num, m.den, table=True) is None
    assert chk.zpk_rounding_problem(doc, 4, 1, 0, False, table[0].num, table[0].den) is None  # not the used form
    assert "not the rounding member" in chk.zpk_rounding_problem(doc, 4, 1, 1, False, table[0].num, table[0].den,
                                                                 table=True)
