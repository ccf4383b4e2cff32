"""The rig's requirements and uncertainty sets on a plant of the benchmark batch, re-derived by the independent checker.

The finger specs exercise each of them one at a time (tests/analysis, tests/verify, tests/independent); here
all of them at once, on e^(-0.5 s)/(1 + 0.5 s) with ten samples of dead time and one of computation delay:
Mt, the balanced disk margin, the noise gain, the unmodelled-dynamics weight, the sensor-noise voltage, a load
step's peak error, IAE and recovery, the PID's measurement filter, and gain, time-constant and rounding sets.
"""
import shutil
from pathlib import Path

import pytest

from synth.pipeline import compile_spec
from tests.independent.checker import check_certificate

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "tests" / "data" / "batch-rig" / "fotd-rig-pid.yaml"
LOOP = ("complementary_peak", "disk_margin", "noise_gain", "unmodelled_dynamics", "phase_margin", "peak_sensitivity")
RIG = ("input_noise_rms", "peak_error", "iae", "recovery_time")


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    d = tmp_path_factory.mktemp("batch-rig")
    (d / "plants").mkdir()
    text = (ROOT / "benchmarks" / "batch" / "plants" / "fotd-tau0.5.yaml").read_text()
    (d / "plants" / "fotd-tau0.5.yaml").write_text(text + "identified_band_hz: [0.01, 1]\n")
    spec = d / SPEC.name
    shutil.copy(SPEC, spec)
    res = compile_spec(spec, d / "build", None, report=False)
    return d, spec, d / "build" / spec.stem / "controller.json", res.certificate


def test_every_rig_requirement_is_verified_on_the_batch_plant(compiled):
    _, _, _, cert = compiled
    assert cert["verdict"] == "pass" and cert["computation_delay_samples"] == 1
    loop = {r["name"] for r in cert["verification"]["frequency"]["requirements"]}
    assert set(LOOP) <= loop, loop
    load = next(s for s in cert["verification"]["scenarios"] if s["name"] == "load-step")
    assert set(RIG) <= {r["name"] for r in load["requirements"]}
    assert cert["controller"]["T_f"] > 0  # the measurement filter's time constant, searched
    sets = {u["perturb"]: u for u in cert["verification"]["uncertainty"]}
    assert set(sets) == {"gain", "time_constant", "rounding"}
    assert sets["gain"]["gain_interval"]["set_range_proven_stable"] in (True, False)


def test_the_independent_checker_re_derives_it(compiled):
    """Each quantity's tampering is caught on the finger certificates (tests/independent/test_tampering.py); here the
    checker re-derives them all on a plant with dead time, a computation delay and a measurement filter."""
    d, spec, path, _ = compiled
    assert check_certificate(path, plant_dir=d / "plants", spec_path=spec).ok
