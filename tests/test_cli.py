"""CLI contracts of `synth plants`, `synth analyze` and `synth schema`."""
import json
import re

import pytest

from synth.cli import main


def _run(capsys, *args):
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_plants_json_lists_the_published_thirteen_with_contract_fields(capsys):
    code, out, _ = _run(capsys, "plants", "--json")
    assert code == 0
    plants = json.loads(out)
    published = {f"ipmc{i}-{q}" for i in (1, 2, 3) for q in ("position", "force", "position-spoon")}
    assert published | {"eap-position", "eap-force", "ipmc-interval", "ipmc-position-ct"} <= {p["name"] for p in plants}
    for p in plants:
        for k in ("name", "Ts", "poles", "zeros", "dc_gain", "input_unit", "output_unit", "source", "checks"):
            assert k in p, (p["name"], k)
        assert all(len(z) == 2 for z in p["poles"])
    byname = {p["name"]: p for p in plants}
    assert byname["ipmc2-force"]["dc_gain"] == pytest.approx(1.40e-3, rel=0.01)
    assert any("unstable" in c["message"] for c in byname["ipmc2-force"]["checks"])


def test_the_library_ships_with_the_package(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no plants/ here: the library is found inside the installed package
    code, out, _ = _run(capsys, "plants")
    assert code == 0 and "ipmc1-position " in out
    code, out, _ = _run(capsys, "plants", "ipmc2-force", "--json")
    assert code == 0 and json.loads(out)[0]["open_loop"] == "stable"


def test_plants_one_plant_text(capsys):
    code, out, _ = _run(capsys, "plants", "ipmc1-force")
    assert code == 0 and "Table 4-3" in out and "[warning]" in out


def test_analyze_json_open_loop(capsys):
    code, out, _ = _run(capsys, "analyze", "ipmc1-position", "--json")
    d = json.loads(out)
    assert code == 0
    assert d["phase_margin_deg"] == pytest.approx(40.13, abs=0.01)
    assert len(d["crossovers"]) == 2 and all({"hz", "phase_margin_deg", "in_band"} <= set(c) for c in d["crossovers"])
    for k in ("closed_loop_poles", "stable", "gain_crossover_hz", "gain_margin_db", "step"):
        assert k in d
    assert {"overshoot_pct", "rise_time_s", "settling_time_s", "steady_state"} <= set(d["step"])
    # the interval of stable plant-gain factors ends at the phase crossover of the gain margin
    gi = d["gain_interval"]
    assert gi["low"] == 0.0 and gi["high"] == pytest.approx(10 ** (d["gain_margin_db"] / 20), rel=1e-9)
    assert gi["high_hz"] == pytest.approx(d["phase_crossover_hz"], rel=1e-9)


def test_analyze_with_controller(capsys):
    code, out, _ = _run(capsys, "analyze", "eap-position", "--num", "0.66394 0.01675268 -0.58718732",
                        "--den", "1 0 -1", "--json")
    d = json.loads(out)
    assert code == 0 and d["stable"]
    assert d["step"]["steady_state"] == pytest.approx(1.0)
    assert 0.17 < d["gain_crossover_hz"] < 0.18


def test_analyze_no_crossover_gives_null(capsys):
    code, out, _ = _run(capsys, "analyze", "ipmc3-position", "--json")
    assert json.loads(out)["phase_margin_deg"] is None


@pytest.mark.parametrize("args,fragment", [
    (["analyze", "nope"], "unknown plant 'nope'"),
    (["analyze", "ipmc1-position", "--num", "1 x", "--den", "1 -1"], "expected numbers"),
    (["analyze", "ipmc1-position", "--num", "1 2 3", "--den", "1 -1"], "improper"),
    (["analyze", "ipmc1-position", "--num", "1"], "go together"),
    (["analyze", "ipmc1-position", "--num", "1", "--den", "0 1"], "leading coefficient"),
    (["plants", "ipmc9"], "unknown plant"),
    (["frobnicate"], "invalid choice"),
    (["compile", "specs/does-not-exist.yaml"], "file not found"),
])
def test_bad_input_exit_2_no_traceback(capsys, args, fragment):
    code, out, err = _run(capsys, *args)
    assert code == 2
    assert fragment in err
    assert "Traceback" not in err


def test_schema_is_json_schema(capsys):
    code, out, _ = _run(capsys, "schema")
    s = json.loads(out)
    assert code == 0 and s["type"] == "object"
    assert {"plant", "controller", "actuator", "requirements", "scenarios"} <= set(s["properties"])


def test_every_spec_validates_against_the_printed_schema(capsys, root):
    jsonschema = pytest.importorskip("jsonschema")
    from ruamel.yaml import YAML
    main(["schema"])
    schema = json.loads(capsys.readouterr().out)
    for spec in sorted((root / "specs").glob("*.yaml")):
        doc = json.loads(json.dumps(YAML(typ="safe").load(spec.read_text())))
        jsonschema.validate(doc, schema)


def test_every_certificate_validates_against_the_printed_certificate_schema(capsys, root, tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    assert main(["schema", "--certificate"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["title"] == "synth certificate"
    certs = sorted((root / "controllers").glob("*.json"))
    assert certs
    for c in certs:
        jsonschema.validate(json.loads(c.read_text()), schema)
    # a certificate that does not fit is refused by name, exit 2, before anything is verified
    bad = json.loads(certs[0].read_text())
    bad["verification"]["summary"]["passed"] = "yes"
    ctl = tmp_path / "controllers"
    ctl.mkdir()
    (ctl / certs[0].name).write_text(json.dumps(bad))
    code = main(["verify", str(root / bad["spec"]), "--controllers", str(ctl)])
    err = capsys.readouterr().err
    assert code == 2 and "not a synth certificate: verification.summary.passed" in err and "Traceback" not in err


def test_explain_traces_every_term_to_its_spec_line(capsys):
    import json as _json
    from synth.search.evaluate import BatchEvaluator
    from synth.spec.load import load_problem
    assert main(["explain", "specs/ipmc1-position-pid.yaml", "--json"]) == 0
    x = _json.loads(capsys.readouterr().out)
    assert len(x["terms"]) == len(BatchEvaluator(load_problem("specs/ipmc1-position-pid.yaml")).columns)
    text = open("specs/ipmc1-position-pid.yaml").read().splitlines()
    for t in x["terms"]:
        if t["requirement"] == "closed_loop_stable":  # asked by no line: every design is held to it
            assert t["source"] == "specs/ipmc1-position-pid.yaml (always)"
            continue
        path, line = t["source"].rsplit(":", 1)
        assert path == "specs/ipmc1-position-pid.yaml"
        src = text[int(line) - 1]
        field = {"phase_margin": "phase_margin_min", "peak_sensitivity": "peak_sensitivity_max",
                 "crossover": "crossover_max", "zero_steady_state_error": "zero_steady_state_error",
                 "tracking_error": "tracking_error_max"}.get(t["requirement"], t["requirement"] + "_max")
        assert field in src, (t, src)
    names = [v["name"] for v in x["variables"]]
    assert "saturated-mode factor" in names and x["objective"]["name"] == "fastest_settling"
    limit = next(c for c in x["checks"] if c["check"] == "physical limit on settling")
    assert "settling_time_max" in text[int(limit["source"].rsplit(":", 1)[1]) - 1]


def test_explain_prints_fixed_parameters_as_the_spec_gives_them(capsys, tmp_path):
    spec = tmp_path / "mpc.yaml"
    src = open("specs/ipmc3-position-mpc.yaml").read()
    assert "sigma: [1e-4, 1]" in src
    spec.write_text(src.replace("sigma: [1e-4, 1]", "sigma: 0").replace("horizon: [25, 50]", "horizon: 50"))
    assert main(["explain", str(spec)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^  sigma +fixed at 0$", out, re.M) and re.search(r"^  horizon +fixed at 50$", out, re.M)
    assert re.search(r"^  q +fixed at 1$", out, re.M) and "log10 sigma" not in out and "horizon index" not in out
    assert main(["explain", "specs/ipmc1-position-pid.yaml"]) == 0
    assert "decision variables" in capsys.readouterr().out


def test_verify_junit_has_one_case_per_requirement_and_fails_what_moved(capsys, tmp_path):
    import xml.etree.ElementTree as ET
    ctl = tmp_path / "controllers"
    ctl.mkdir()
    lock = json.loads(open("controllers/ipmc3-position-pid.json").read())
    (ctl / "ipmc3-position-pid.json").write_text(json.dumps(lock))
    bad = json.loads(json.dumps(lock))
    bad["controller"]["state_space"]["D"] = [3.0 * v for v in bad["controller"]["state_space"]["D"]]
    (ctl / "ipmc3-position-lqr.json").write_text(json.dumps(dict(bad, spec="specs/ipmc3-position-lqr.yaml")))
    code = main(["verify", "specs/ipmc3-position-pid.yaml", "specs/ipmc3-position-lqr.yaml", "--controllers", str(ctl),
                 "--junit", str(tmp_path / "v.xml")])
    capsys.readouterr()
    assert code == 1
    suites = {s.get("name"): s for s in ET.parse(tmp_path / "v.xml").getroot()}
    good = suites["specs/ipmc3-position-pid.yaml"]
    n = sum(len(s["requirements"]) for s in lock["verification"]["scenarios"]) + \
        len(lock["verification"]["frequency"]["requirements"]) + 1
    assert int(good.get("tests")) == n and good.get("failures") == "0"
    broken = suites["specs/ipmc3-position-lqr.yaml"]
    assert int(broken.get("failures")) >= 1
    assert any(tc.get("name") == "lock" and tc.find("failure") is not None for tc in broken)


def test_verify_recorded_members_checks_the_sets_record_without_their_simulations(capsys, tmp_path):
    ctl = tmp_path / "controllers"
    ctl.mkdir()
    lock = json.loads(open("controllers/ipmc3-force-robust.json").read())
    (ctl / "ipmc3-force-robust.json").write_text(json.dumps(lock))
    assert main(["verify", "specs/ipmc3-force-robust.yaml", "--controllers", str(ctl), "--recorded-members"]) == 0
    out = capsys.readouterr().out
    assert "OK" in out and "recorded summaries checked" in out
    m = lock["verification"]["uncertainty"][1]["members"][4]
    m["den"][1] *= 1.0001  # another member than the seed draws
    (ctl / "ipmc3-force-robust.json").write_text(json.dumps(lock))
    assert main(["verify", "specs/ipmc3-force-robust.yaml", "--controllers", str(ctl), "--recorded-members"]) == 1
    out = capsys.readouterr().out
    assert f"time-constant-20pct: member {m['member']}'s recorded den is not the model the spec's seed draws" in out
