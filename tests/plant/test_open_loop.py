"""Integrating, unstable and delayed plants: declared in the plant file, built, checked and perturbed as declared."""
import math
from pathlib import Path

import numpy as np
import pytest

from synth.errors import PlantError
from synth.families.scales import stabilising_p_gains
from synth.plant.library import load_plant
from synth.plant.uncertainty import corner_plants, low_frequency_gain, perturbed_plants

DATA = Path(__file__).resolve().parents[1] / "data" / "plants"


def _plant_file(tmp_path, name, extra, den="[1, -0.5]", num="[0.1]", ts=0.004):
    f = tmp_path / f"{name}.yaml"
    f.write_text(f"name: {name}\ndescription: t\nquantity: position\ninput_unit: V\noutput_unit: mm\n"
                 f"sample_time: {ts}\n{extra}published:\n  tf: {{num: {num}, den: {den}, source: t}}\nuse: tf\n"
                 "use_reason: t\nprovenance: t\n")
    return f


def test_declared_integrating_plant_reports_its_pole_at_one_as_information():
    p = load_plant(DATA / "integrating-third-order.yaml")
    assert p.open_loop == "integrating" and p.band_hz is None
    assert math.isinf(p.dc_gain)
    stab = [f for f in p.checks if f.check.startswith("stability[")]
    assert [f.severity for f in stab] == ["info"] and "1 pole(s) at z = 1" in stab[0].message


def test_declared_unstable_plant_reports_the_pole_outside():
    p = load_plant(DATA / "unstable-second-order.yaml")
    stab = [f for f in p.checks if f.check.startswith("stability[")]
    assert stab[0].severity == "info" and "1.01005" in stab[0].message
    assert p.dc_gain == pytest.approx(-1.0, rel=1e-9)


@pytest.mark.parametrize("extra, den, fragment", [
    ("", "[1, -1.5]", "is unstable"),
    ("", "[1, -1]", "pole(s) at z = 1"),
    ("open_loop: integrating\n", "[1, -0.5]", "declared integrating but has no pole at z = 1"),
    ("open_loop: unstable\n", "[1, -0.5]", "declared unstable but has no pole outside"),
    ("open_loop: integrating\n", "[1, -2.5, 1.5]", "is unstable"),  # an integrator and a pole at 1.5
])
def test_a_declaration_the_model_does_not_bear_out_is_an_error(tmp_path, extra, den, fragment):
    p = load_plant(_plant_file(tmp_path, "x", extra, den=den))
    errs = [f for f in p.checks if f.severity == "error"]
    assert errs and fragment in errs[0].message


@pytest.mark.parametrize("delay, samples", [("3 samples", 3), (3, 3), ("0.012 s", 3), ("12 ms", 3),
                                            ("{value: 0.0101 s, round: true}", 3)])
def test_input_delay_in_samples_or_seconds(tmp_path, delay, samples):
    p = load_plant(_plant_file(tmp_path, "d", f"input_delay: {delay}\n"))
    assert p.input_delay_samples == samples
    assert list(p.den) == [1.0, -0.5] + [0.0] * samples and list(p.num) == [0.1]
    # dead time changes the phase, not the magnitude
    z = np.exp(1j * 0.3)
    assert abs(np.polyval(p.num, z) / np.polyval(p.den, z)) == pytest.approx(abs(0.1 / (z - 0.5)), rel=1e-12)


@pytest.mark.parametrize("delay, fragment", [("0.01 s", "not a whole number"), ("-1 samples", "expected"),
                                             ("3 apples", "expected")])
def test_bad_input_delay_is_a_located_error(tmp_path, delay, fragment):
    with pytest.raises(PlantError) as e:
        load_plant(_plant_file(tmp_path, "d", f"input_delay: {delay}\n"))
    assert fragment in e.value.message and e.value.location is not None and e.value.location.line == 7


def test_continuous_plant_with_dead_time_gets_whole_samples():
    p = load_plant(DATA / "lag-dead-time.yaml")
    assert p.input_delay_samples == 10 and p.Ts == 0.05
    # a 1 s step response: nothing for 0.5 s, then 1 - exp(-(t - 0.5))
    from synth.sim.closedloop import tf_to_ss
    G = tf_to_ss(p.num, p.den)
    x = np.zeros(G.n)
    y = []
    for _ in range(40):
        y.append(float(G.C @ x))
        x = G.A @ x + G.B * 1.0
    t = np.arange(40) * p.Ts
    assert np.allclose(y[:11], 0.0, atol=1e-12)
    assert np.allclose(y[11:], 1 - np.exp(-(t[11:] - 0.5)), atol=1e-9)  # zoh adds its own sample


def test_pole_radius_members_keep_unstable_poles_unstable_and_integrators_at_one():
    p = load_plant(DATA / "unstable-second-order.yaml")
    for m in perturbed_plants(p, "pole_radius", 20, seed=2, amount=0.05) + corner_plants(p, "pole_radius", 0.05):
        r = np.sort(np.abs(m.poles()))
        assert r[-1] >= 1.0001 - 1e-12 and r[0] < 1
        assert m.dc_gain == pytest.approx(p.dc_gain, rel=1e-9)
    q = load_plant(DATA / "integrating-third-order.yaml")
    v0 = low_frequency_gain(q.num, q.den)
    for m in perturbed_plants(q, "pole_radius", 10, seed=4, amount=0.05):
        poles = m.poles()
        assert np.min(np.abs(poles - 1.0)) < 1e-9  # the integrator is structural
        assert low_frequency_gain(m.num, m.den) == pytest.approx(v0, rel=1e-6)


def test_stabilising_p_gains_of_an_unstable_first_order_plant_match_the_closed_form():
    # 1/(s - 1) under zoh: z - a + k b = 0 is stable for k in ((a - 1)/b, (a + 1)/b), a = e^Ts, b = e^Ts - 1
    Ts = 0.1
    a, b = math.exp(Ts), math.exp(Ts) - 1
    lo, hi = stabilising_p_gains([b], [1, -a])
    assert lo > (a - 1) / b and hi < (a + 1) / b
    assert lo == pytest.approx((a - 1) / b, rel=1e-5) and hi == pytest.approx((a + 1) / b, rel=1e-5)
    assert stabilising_p_gains([1.0], [1, -3.0, 2.25]) is None  # a double pole at 1.5: no P gain stabilises it


def test_many_slow_stable_poles_have_a_finite_dc_gain():
    # 1/(s + 1)^8 at Ts = 0.1 s: den(1) is 6.7e-9, yet no pole lies at z = 1 (a threshold on den(1) called it inf)
    import control as ct
    from synth.plant.model import DiscreteTF
    d = ct.c2d(ct.tf([1.0], np.poly(-np.ones(8))), 0.1, "zoh")
    G = DiscreteTF(np.asarray(d.num[0][0], float), np.asarray(d.den[0][0], float), 0.1)
    assert abs(float(np.polyval(G.den, 1.0))) < 1e-8
    assert np.isclose(G.dcgain(), 1.0, rtol=1e-5)
    H = DiscreteTF(np.array([0.1]), np.polymul([1.0, -1.0], [1.0, -0.5]), 0.1)  # an integrator: infinite gain
    assert H.dcgain() == np.inf


@pytest.mark.parametrize("den, dc", [
    (np.poly([1.0, 1.0, 1.0]), math.inf),            # a triple pole at z = 1: np.roots spreads it by ~1e-5
    (np.poly([1.0, 1.0, 1.0, 1.0]), math.inf),       # quadruple: spread ~1e-4
    (np.array([1.0, -(1 - 5e-7)]), 1.0),              # a slow stable pole (tau = 200 s at Ts = 0.1 ms): finite
])
def test_dc_gain_of_repeated_integrators_and_of_slow_stable_poles(den, dc):
    from synth.plant.model import DiscreteTF
    num = np.array([1.0]) if dc == math.inf else np.array([5e-7])
    g = DiscreteTF(num, np.asarray(den, float), 0.01).dcgain()
    assert g == dc if dc == math.inf else np.isclose(g, dc, rtol=1e-6)


def test_a_factor_z_minus_1_common_to_num_and_den_cancels():
    from synth.plant.model import DiscreteTF
    assert np.isclose(DiscreteTF(np.array([1.0, -1.0]), np.polymul([1.0, -1.0], [1.0, -0.5]), 0.1).dcgain(), 2.0)
