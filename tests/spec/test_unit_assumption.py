"""An assumed output unit: the verdicts that rest on it are named, those that do not are not."""
from synth.spec.load import load_problem

SPEC = """\
plant: ipmc2-position-spoon
controller: {family: pid}
actuator: {min: -3 V, max: 3 V}
requirements: {overshoot_max: 20 %, tracking_error_max: TE}
scenarios:
  - {name: bare, duration: 5 s, reference: [{at: 1 s, value: 0.4}]}
  - {name: in-mm, duration: 5 s, reference: [{at: 1 s, value: 0.4 mm}]}
  - name: noisy
    duration: 5 s
    reference: [{at: 1 s, value: 0.4}]
    noise_std: 1 um
"""


def _problem(tmp_path, te):
    f = tmp_path / "s.yaml"
    f.write_text(SPEC.replace("TE", te))
    return load_problem(f)


def test_values_written_with_the_unit_are_named_and_bare_numbers_are_not(tmp_path):
    ua = _problem(tmp_path, "0.5").unit_assumption
    assert ua["plants"] == ["ipmc2-position-spoon"] and ua["output_unit"] == "mm"
    by = {d["scenario"]: d for d in ua["depends"]}
    assert set(by) == {"in-mm", "noisy"}
    assert by["in-mm"]["written_with_unit"] == ["reference[0]"]
    assert by["noisy"]["written_with_unit"] == ["noise_std"]
    assert by["in-mm"]["verdicts"] == "every requirement of the scenario"


def test_a_tracking_error_limit_in_mm_makes_the_tracking_verdicts_rest_on_the_unit(tmp_path):
    by = {d["scenario"]: d for d in _problem(tmp_path, "0.5 mm").unit_assumption["depends"]}
    assert by["bare"]["verdicts"] == "tracking_error"


def test_a_plant_with_a_stated_unit_carries_no_assumption(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text(SPEC.replace("ipmc2-position-spoon", "ipmc2-position").replace("TE", "0.5 mm"))
    assert load_problem(f).unit_assumption is None
