"""The committed controllers verified with Mt, disk margin, noise gain and unmodelled-dynamics requirements added.

The verifier's values (per member plant of a multi-plant spec, like Ms) must be the independent checker's
(tests/independent/loop_peaks.py, which shares no code with synth), and every certificate's frequency section
reports the peaks whether or not they are required.
"""
import importlib.util
import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from synth.analysis.peaks import UnmodelledDynamics
from synth.certificate import design_from_certificate
from synth.spec.load import load_problem
from synth.verify.verifier import verify

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("_loop_peaks_ref", ROOT / "tests" / "independent" / "loop_peaks.py")
ref = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ref)

ADDED = {"complementary_peak_max": 1.3, "disk_margin_min": 40.0, "noise_gain_max": 20.0,
         "unmodelled_dynamics": UnmodelledDynamics(0.2, 2.0, 2.0)}


@pytest.mark.parametrize("name", ["ipmc1-position-pid", "ipmc2-position-lqr",
                                  "ipmc-position-shared-pid"])
def test_lock_controllers_with_the_peak_requirements(name):
    problem = load_problem(ROOT / "specs" / f"{name}.yaml")
    cert = json.loads((ROOT / "controllers" / f"{name}.json").read_text(encoding="utf-8"))
    # the loop alone: no scenario is simulated, no uncertainty set drawn
    problem = replace(problem, scenarios=(), uncertainty=(), requirements=problem.requirements.replace(**ADDED))
    v = verify(problem, design_from_certificate(cert, problem))
    c = cert["controller"]
    limits = {"complementary_peak_max": 1.3, "disk_margin_min": 40.0, "noise_gain_max": 20.0,
              "unmodelled_dynamics": {"in_band": "20 %", "beyond": "200 %", "from": 2}}
    members = [(p.name, p) for p in problem.members]
    for plant_name, p in members:
        pm = type("Plant", (), {"num": tuple(p.num), "den": tuple(p.den), "Ts": p.Ts, "band_hz": p.band_hz})
        mine = ref.requirements(pm, c, limits, True)
        got = {r.name: r for r in v.frequency_requirements
               if r.name in mine and (r.plant is None or r.plant == plant_name)}
        assert set(got) == set(mine), (plant_name, sorted(got))
        for n, (val, lim, kind, passed) in mine.items():
            # rel 1e-6, the checker's tolerance: its grid starts at 1e-6 Hz, synth's at 1e-4 Hz, and |T| of a loop with
            # integral action approaches 1 at DC (LQR: 0.99999997 at 1e-4 Hz, 1 + 8e-11 below)
            assert got[n].value == pytest.approx(val, rel=1e-6), (plant_name, n)
            assert (got[n].limit, got[n].kind, got[n].passed) == (lim, kind, passed), (plant_name, n)
    fd = v.frequency_dict()
    for k in ("complementary_peak", "complementary_peak_hz", "disk_margin_alpha", "disk_margin_deg",
              "disk_margin_gain_db", "disk_margin_hz", "noise_gain", "noise_gain_hz", "unmodelled_dynamics_peak",
              "sensitivity_disk_gain_range", "sensitivity_disk_phase_margin_deg"):
        assert k in fd, k
    assert "disk_gain_margin" not in fd and "disk_phase_margin_deg" not in fd
    assert math.isclose(fd["disk_margin_deg"], math.degrees(2 * math.atan(fd["disk_margin_alpha"] / 2)), rel_tol=1e-12)
    if len(members) > 1:
        assert [m["plant"] for m in fd["plants"]] == [n for n, _ in members]
        assert all("complementary_peak" in m and "disk_margin_deg" in m and "noise_gain" in m for m in fd["plants"])
