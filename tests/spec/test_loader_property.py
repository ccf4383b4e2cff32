"""Property: any document fed to the spec loader is either accepted or rejected with the tool's own error."""
import string

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ruamel.yaml import YAML

from synth.errors import SynthError
from synth.spec.load import load_problem

KEYS = ["plant", "controller", "actuator", "requirements", "scenarios", "objective", "family", "form", "min", "max",
        "overshoot_max", "rise_time_max", "settling_time_max", "phase_margin_min", "name", "duration", "reference",
        "at", "value", "ramp", "anti_windup", "compare_with", "num", "den", "expect_infeasible", "settling_band"]
SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["ipmc1-position", "pid", "zoh", "3 V", "-3 V", "20 %", "2.5 s", "0.6 mm", "1 mN", "60 deg",
                     "fastest_settling", "x", "", "1e400 s", "nan mm"]),
    st.text(string.printable, max_size=12),
)
DOCS = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                     st.dictionaries(st.sampled_from(KEYS), inner, max_size=6)),
                    max_leaves=25)
VALIDISH = st.fixed_dictionaries({
    "plant": st.sampled_from(["ipmc1-position", "ipmc2-force", "nope", "../x.yaml"]),
    "controller": st.fixed_dictionaries({"family": st.sampled_from(["pid", "lqr"])}, optional={"anti_windup": SCALARS}),
    "actuator": st.fixed_dictionaries({"min": SCALARS, "max": SCALARS}),
    "requirements": st.dictionaries(st.sampled_from(KEYS[10:14] + ["settling_band"]), SCALARS, max_size=4),
    "scenarios": st.lists(st.fixed_dictionaries({"name": st.sampled_from(["a", "b", "bad name"]), "duration": SCALARS,
                                                 "reference": st.lists(st.fixed_dictionaries(
                                                     {"at": SCALARS, "value": SCALARS}), max_size=2)}), max_size=2),
})


def _check(tmp_path_factory, doc):
    p = tmp_path_factory.mktemp("prop") / "spec.yaml"
    y = YAML(typ="safe")
    with p.open("w") as fh:
        y.dump(doc, fh)
    try:
        load_problem(p)
    except SynthError:
        pass


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=DOCS)
def test_arbitrary_documents(tmp_path_factory, doc):
    _check(tmp_path_factory, doc)


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=VALIDISH)
def test_nearly_valid_documents(tmp_path_factory, doc):
    _check(tmp_path_factory, doc)
