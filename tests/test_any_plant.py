"""Integrating, open-loop unstable and delayed plants compile to verified controllers (user plant files beside the spec)."""
import json
import math

import pytest

from synth.cli import main
from synth.lock import verify_locked

SPECS = ["integrating-third-order-pid", "unstable-second-order-pid", "lag-dead-time-pid",
         "integrating-third-order-lqr", "unstable-second-order-lqr", "integrating-third-order-mpc"]


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    out = tmp_path_factory.mktemp("anyplant")
    code = main(["compile", *[f"tests/data/{s}.yaml" for s in SPECS], "--out", str(out / "build"), "--controllers",
                 str(out / "ctl"), "--no-report"])
    return code, out


@pytest.mark.parametrize("stem", SPECS)
def test_compiles_to_a_passing_certificate(compiled, stem):
    code, out = compiled
    assert code == 0
    cert = json.loads((out / "ctl" / f"{stem}.json").read_text())
    assert cert["verdict"] == "pass"
    s = cert["verification"]["summary"]
    assert math.isfinite(s["settling_time_s_worst"]) and s["settling_time_s_worst"] < 10
    row = cert["plants"][0]
    assert row["file"].endswith(f"tests/data/plants/{stem.rsplit('-', 1)[0]}.yaml")
    if "dead-time" in stem:
        assert row["input_delay_samples"] == 10 and row["den"][-10:] == [0.0] * 10
        assert "stability_scope" not in cert
    else:
        assert row["open_loop"] in ("integrating", "unstable")
        assert "only locally" in cert["stability_scope"]
    ok, msgs = verify_locked(f"tests/data/{stem}.yaml", out / "ctl")
    assert ok, msgs


def test_unstable_plant_design_is_stable_in_closed_loop_and_the_limit_is_bounded(compiled):
    _, out = compiled
    cert = json.loads((out / "ctl" / "unstable-second-order-pid.json").read_text())
    req = {r["name"]: r for sc in [cert["verification"]["frequency"]] for r in sc.get("requirements", [])}
    assert req["closed_loop_stable"]["passed"] and req["closed_loop_stable"]["value"] < 1
    e = cert["verification"]["physical_limit"]["entries"][0]
    assert e["lower_bound_s"] > 0 and e["lp_unknown"] == 0  # the LP works from the unstable equilibrium too


def test_mpc_on_an_integrating_plant_estimates_an_input_disturbance(compiled):
    _, out = compiled
    cert = json.loads((out / "ctl" / "integrating-third-order-mpc.json").read_text())
    assert cert["controller"]["law"]["disturbance_model"] == "input"
    assert "input disturbance" in cert["controller"]["observer"]
    # the spec searches the disturbance noise over [1e-12, 1e-6]: the chosen value lies inside and the law uses it
    wd = cert["controller"]["disturbance_noise"]
    assert 1e-12 <= wd <= 1e-6
    assert cert["solver"]["box"]["coordinates"][-1] == "log10 disturbance_noise"


def test_an_output_disturbance_on_an_integrating_plant_is_refused_with_the_reason(tmp_path, capsys):
    spec = tmp_path / "s.yaml"
    plants = tmp_path / "plants"
    plants.mkdir()
    (plants / "integrating-third-order.yaml").write_text(
        open("tests/data/plants/integrating-third-order.yaml").read())
    spec.write_text(open("tests/data/integrating-third-order-pid.yaml").read().replace(
        "controller: {family: pid, setpoint_weights: {b: [0, 1], c: 0}}",
        "controller: {family: mpc, disturbance_model: output}"))
    code = main(["compile", str(spec), "--out", str(tmp_path / "b"), "--controllers", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert code == 2 and "not observable" in err and "Traceback" not in err
