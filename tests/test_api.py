"""The Python API: its doctests, python-control objects that match the certificate, compile that writes nothing."""
import doctest
import json
import math

import numpy as np
import pytest

import synth
import synth.api
from synth.certificate import Certificate

ONE_PER_FAMILY = ["ipmc3-position-pid", "ipmc3-position-lqr", "ipmc3-position-mpc"]


def test_the_api_doctests_run():
    res = doctest.testmod(synth.api, optionflags=doctest.ELLIPSIS)
    assert res.attempted >= 6 and res.failed == 0


def test_dir_of_synth_is_the_api():
    names = dir(synth)
    for n in ("load_spec", "compile", "verify_certificate", "load_plant", "__version__"):
        assert n in names
    assert "os" not in names


@pytest.mark.parametrize("stem", ONE_PER_FAMILY)
def test_to_control_closes_the_certified_loop(stem):
    import control as ct
    res = synth.verify_certificate(f"controllers/{stem}.json")
    assert res.ok, res.messages
    cert = json.loads(open(f"controllers/{stem}.json").read())
    K = res.controller.to_control()
    G = synth.load_plant(cert["plant"]).to_control()
    assert K.input_labels == ["r", "y"] and K.output_labels == ["u"] and K.dt == cert["controller"]["Ts"]
    # the closed loop r -> y, closed by python-control from the two objects
    T = ct.interconnect([K, G], inplist=["r"], outlist=["y"])
    radius = float(np.max(np.abs(T.poles())))
    stable = next(r for r in cert["verification"]["frequency"]["requirements"] if r["name"] == "closed_loop_stable")
    assert radius == pytest.approx(stable["value"], rel=1e-6)
    # the feedback path is -K from y: C(z) with u = -C(z) y
    C = res.controller.feedback_path()
    Ky = ct.ss(K.A, K.B[:, 1:2], K.C, K.D[:, 1:2], K.dt)
    f = np.logspace(-2, math.log10(0.45 / K.dt), 25)
    z = np.exp(2j * np.pi * f * K.dt)
    np.testing.assert_allclose(C(z), -Ky(z).reshape(-1), rtol=1e-7, atol=1e-12)
    # |L| = 1 at every certified gain crossover, with the certified phase margin there
    for c in cert["verification"]["frequency"]["crossovers"]:
        zc = np.exp(2j * np.pi * c["hz"] * K.dt)
        L = complex(C(zc) * G(zc))
        assert abs(L) == pytest.approx(1.0, rel=1e-6)
        pm = (math.degrees(math.atan2(L.imag, L.real)) + 180.0 + 180.0) % 360.0 - 180.0
        assert abs(pm) == pytest.approx(abs(c["phase_margin_deg"]), abs=1e-4)
    # the unit-step DC gain of the loop is 1 (zero steady-state error, as certified)
    assert float(np.real(T.dcgain())) == pytest.approx(1.0, abs=1e-8)


def test_compile_writes_nothing_unless_asked(tmp_path, monkeypatch):
    spec = synth.load_spec("tests/data/small-pid.yaml")
    monkeypatch.chdir(tmp_path)
    result = synth.compile(spec)
    assert list(tmp_path.iterdir()) == []
    assert result.verdict == "pass" and result.passed and isinstance(result.certificate, Certificate)
    assert result.controller.family == "pid" and result.lock is None
    out = synth.compile(spec, out_dir=tmp_path / "b", controllers_dir=tmp_path / "c")
    assert (tmp_path / "b" / "small-pid" / "controller.json").is_file() and (tmp_path / "c" / "small-pid.json").is_file()
    assert out.lock.action == "write" and out.certificate_dict["controller"] == result.certificate_dict["controller"]


def test_bad_input_is_the_located_error_of_the_cli(tmp_path):
    bad = tmp_path / "x.yaml"
    bad.write_text("plant: ipmc1-position\ncontroler: {family: pid}\n")
    with pytest.raises(synth.api.InputError) as e:
        synth.load_spec(bad)
    assert f"{bad}:2:1" in str(e.value) and "did you mean 'controller'" in str(e.value)
