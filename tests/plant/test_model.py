"""Plant library: every published model loads, matches the dissertation's tables, and reports its data problems."""
import numpy as np
import pytest

from synth.errors import PlantError
from synth.plant.checks import match_roots
from synth.plant.library import list_plants, load_plant

ALL = ["eap-position", "eap-force", "ipmc1-position", "ipmc2-position", "ipmc3-position", "ipmc1-force",
       "ipmc2-force", "ipmc3-force", "ipmc1-position-spoon", "ipmc2-position-spoon", "ipmc3-position-spoon",
       "ipmc-position-ct", "ipmc-interval",
       "ipmc3-position-spoon-signfix"]  # a documented variant, not a published model: the finger-3 sign hypothesis

# Table 4-1 (poles, zeros), Table 4-2, Table 4-3 as printed
TABLE_4_1 = {
    "ipmc1-position": ([-0.0210 + 0.8877j, -0.0210 - 0.8877j, 0.9929, 0.6281], [1.0277 + 0.2136j, 1.0277 - 0.2136j, 0.9396]),
    "ipmc2-position": ([-0.7577 + 0.4146j, -0.7577 - 0.4146j, 0.9943, 0.8814], [0.9784 + 0.2304j, 0.9784 - 0.2304j, 0.9521]),
    "ipmc3-position": ([0.98736, -0.24618 + 0.4507j, -0.24618 - 0.4507j], [1.7069, 0.90632]),
}
TABLE_4_3 = {
    "ipmc1-force": ([0.9954, 0.9718, 0.8795 + 0.1053j, 0.8795 - 0.1053j], [0.9912, 0.9522, 0.4108]),
    "ipmc2-force": ([0.9892, 0.9031, 0.6574], [0.9782, 0.6323]),
    "ipmc3-force": ([0.9919, 0.8780, 0.7243], [0.9822, -0.5331]),
}


def test_library_has_the_thirteen_published_models_and_the_one_variant():
    assert sorted(list_plants()) == sorted(ALL)


@pytest.mark.parametrize("name", ALL)
def test_every_plant_loads_as_discrete_model_at_4ms(name):
    p = load_plant(name)
    assert p.Ts == 0.004
    assert p.Ts == 0.004 and p.tf.Ts == 0.004
    assert p.input_unit == "V"
    assert p.form_used in p.forms
    assert len(p.sha256) == 64


@pytest.mark.parametrize("name", sorted(TABLE_4_1))
def test_position_tf_agrees_with_table_4_1_to_printed_digits(name):
    p = load_plant(name)
    assert p.form_used == "tf"
    poles, zeros = TABLE_4_1[name]
    # the table prints 4 (finger 3: 5) decimals: agreement to within one unit of the last digit
    assert match_roots(p.poles(), poles) <= 1e-4
    assert match_roots(p.zeros(), zeros) <= 1e-4


@pytest.mark.parametrize("name,dc", [("ipmc1-position", 0.292), ("ipmc2-position", 0.274), ("ipmc3-position", 0.225)])
def test_position_dc_gains(name, dc):
    assert load_plant(name).dc_gain == pytest.approx(dc, abs=1e-3)


@pytest.mark.parametrize("name", sorted(TABLE_4_3))
def test_force_model_used_is_table_4_3(name):
    p = load_plant(name)
    assert p.form_used == "zpk"
    poles, zeros = TABLE_4_3[name]
    assert match_roots(p.poles(), poles) < 1e-9
    assert match_roots(p.zeros(), zeros) < 1e-9
    assert np.max(np.abs(p.poles())) < 1


@pytest.mark.parametrize("name,dc", [("ipmc1-force", 1.24e-3), ("ipmc2-force", 1.40e-3), ("ipmc3-force", 0.92e-3)])
def test_force_dc_gains_from_table(name, dc):
    assert load_plant(name).dc_gain == pytest.approx(dc, rel=0.01)


def test_force_tf_rounding_problems_are_reported():
    f1 = {f.check: f for f in load_plant("ipmc1-force").checks}
    assert f1["stability[tf]"].severity == "warning"
    assert f1["stability[tf]"].value == pytest.approx(1.0, abs=1e-4)
    f2 = {f.check: f for f in load_plant("ipmc2-force").checks}
    assert "unstable" in f2["stability[tf]"].message
    assert f2["stability[tf]"].value == pytest.approx(1.0074, abs=1e-4)
    assert f2["pole_mismatch[zpk~tf]"].severity == "warning"


def test_eap_force_tf_agrees_with_table_4_2():
    p = load_plant("eap-force")
    poles = [-0.6761, 0.9915, 0.5973 + 0.1760j, 0.5973 - 0.1760j]
    assert match_roots(p.poles(), poles) < 5e-4


def test_eap_position_has_feedthrough_and_armax_disagreement_reported():
    p = load_plant("eap-position")
    assert p.has_feedthrough
    checks = {f.check: f for f in p.checks}
    assert "feedthrough" in checks
    assert checks["stability[armax]"].severity == "warning"
    assert checks["pole_mismatch[tf~armax]"].value > 0.1


def test_spoon_three_sign_suspicion_kept_as_printed():
    p = load_plant("ipmc3-position-spoon")
    assert p.num[-1] == pytest.approx(437.8)  # not "fixed"
    assert p.dc_gain == pytest.approx(2.58e4, rel=0.01)
    assert any("437.8" in n for n in p.notes)


def test_ct_model_discretised_by_zoh():
    import control as ct
    p = load_plant("ipmc-position-ct")
    ref = ct.sample_system(ct.tf([97.931, 93870, 8.6441e6, 1.6758e8], [1, 887.96, 3.5973e5, 2.4088e8, 4.677e8]),
                           0.004, "zoh")
    assert np.allclose(np.sort_complex(p.poles()), np.sort_complex(ref.poles()))
    assert p.dc_gain == pytest.approx(1.6758e8 / 4.677e8, rel=1e-9)


def test_interval_model_checks_sample_the_boxes():
    p = load_plant("ipmc-interval")
    checks = {f.check: f for f in p.checks}
    assert 0 < checks["interval_stability"].value < 0.05
    assert "DC gain from" in checks["interval_dc_gain"].message


def test_unknown_plant_suggests_nearest():
    with pytest.raises(PlantError, match="did you mean 'ipmc1-position'"):
        load_plant("ipmc1-positon")
