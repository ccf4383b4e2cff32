"""The whole chain on small specs: certificate contents, independent re-simulation, lock files, failures."""
import csv
import json
import shutil

import numpy as np
import pytest
from scipy.signal import lfilter

from synth.cli import main
from synth.pipeline import compile_spec, verify_locked
from synth.plant.model import load_plant

TIMING_KEYS = {"wall_s", "wall_s_total"}


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("small")
    res = compile_spec("tests/data/small-pid.yaml", d / "build", d / "controllers")
    return res, d


def test_certificate_has_the_contract_fields(small):
    res, d = small
    c = json.loads((d / "build" / "small-pid" / "controller.json").read_text())
    assert c["passed"] is True and res.passed
    for k in ("spec", "spec_sha256", "plant_sha256", "controller", "verification", "solver"):
        assert k in c
    ctl = c["controller"]
    assert ctl["type"] == "pid" and ctl["Ts"] == 0.004
    for k in ("num", "den", "Kc", "Kp", "Ki", "Kd", "T", "Ka"):
        assert k in ctl
    sc = c["verification"]["scenarios"][0]
    assert {"name", "plant", "csv", "metrics", "requirements", "passed"} <= set(sc)
    for r in sc["requirements"]:
        assert {"name", "limit", "value", "passed"} <= set(r)
    fr = c["verification"]["frequency"]
    assert {"phase_margin_deg", "gain_margin_db", "gain_crossover_hz"} <= set(fr)
    for k in ("backend", "status", "iterations", "wall_s"):
        assert k in c["solver"]
    assert (d / "controllers" / "small-pid.json").is_file()


def test_csv_resimulated_from_the_published_plant_reproduces_y(small):
    _, d = small
    c = json.loads((d / "build" / "small-pid" / "controller.json").read_text())
    path = d / "build" / "small-pid" / c["verification"]["scenarios"][0]["csv"]
    with path.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "r", "y", "u"]
    data = np.array(rows[1:], float)
    p = load_plant("ipmc3-position")
    num = np.concatenate([np.zeros(len(p.den) - len(p.num)), p.num])  # align powers of z for lfilter
    y = lfilter(num, p.den, data[:, 3])  # independent of synth's simulator
    assert np.max(np.abs(y - data[:, 2])) < 1e-7
    assert np.all(np.abs(data[:, 3]) <= 3.0)


def test_verify_accepts_the_lock_and_rejects_a_changed_spec(small, tmp_path):
    _, d = small
    ok, msgs = verify_locked("tests/data/small-pid.yaml", d / "controllers")
    assert ok, msgs
    spec = tmp_path / "small-pid.yaml"
    shutil.copy("tests/data/small-pid.yaml", spec)
    spec.write_text(spec.read_text().replace("overshoot_max: 20 %", "overshoot_max: 19 %"))
    ok, msgs = verify_locked(spec, d / "controllers")
    assert not ok and "changed" in msgs[0]


def test_verify_detects_a_tampered_certificate(small, tmp_path):
    _, d = small
    c = json.loads((d / "controllers" / "small-pid.json").read_text())
    c["controller"]["state_space"]["D"] *= 3.0
    (tmp_path / "small-pid.json").write_text(json.dumps(c))
    ok, msgs = verify_locked("tests/data/small-pid.yaml", tmp_path)
    assert not ok


def test_compile_is_deterministic_apart_from_timing(small, tmp_path):
    res, _ = small
    again = compile_spec("tests/data/small-pid.yaml", tmp_path / "b", tmp_path / "c")

    def strip(o):
        if isinstance(o, dict):
            return {k: strip(v) for k, v in o.items() if k not in TIMING_KEYS}
        if isinstance(o, list):
            return [strip(v) for v in o]
        return o
    assert strip(json.loads(json.dumps(res.certificate, default=str))) == \
        strip(json.loads(json.dumps(again.certificate, default=str)))


def test_failed_compile_keeps_last_good_certificate(tmp_path, capsys):
    ctl = tmp_path / "controllers"
    ctl.mkdir()
    good = ctl / "impossible-pid.json"
    good.write_text('{"last": "good"}\n')
    code = main(["compile", "tests/data/impossible-pid.yaml", "--out", str(tmp_path / "b"), "--controllers", str(ctl)])
    out = capsys.readouterr().out
    assert code == 1
    assert "settling_time" in out and "not met" in out
    assert good.read_text() == '{"last": "good"}\n'
    assert json.loads((tmp_path / "b" / "impossible-pid" / "controller.json").read_text())["passed"] is False


def test_unreachable_reference_is_diagnosed_with_largest_position(tmp_path, capsys):
    code = main(["compile", "tests/data/unreachable-pid.yaml", "--out", str(tmp_path / "b"),
                 "--controllers", str(tmp_path / "c")])
    out = capsys.readouterr().out
    assert code == 0  # diagnosed as the spec expects
    c = json.loads((tmp_path / "b" / "unreachable-pid" / "controller.json").read_text())
    d = c["diagnosis"][0]
    assert d["requirement"] == "steady_state_reachability"
    assert d["largest_reachable"] == pytest.approx(3 * load_plant("ipmc3-position").dc_gain)
    assert "0.6757 mm" in out
    assert c["passed"] is False and c["expected_infeasible_ok"] is True
