"""A project of one's own: specs/ + plants/ + pyproject.toml outside this repository, without environment variables.

The project root is the nearest directory at or above the spec holding a pyproject.toml; its plants/ (or the
folders of [tool.synth] plants) are found by name beside the library, $SYNTH_PLANTS adds folders without hiding
the library, and a plant path may go anywhere inside the root but not out of it.
"""
import json
import shutil
from pathlib import Path

import pytest

from synth.cli import main

MOTOR = """\
name: motor-stage
description: DC-motor position stage 1/(s (0.05 s + 1)) rad/V
quantity: position
input_unit: V
output_unit: rad
sample_time: 0.001
open_loop: integrating
discretization: zoh
published:
  ct_tf: {num: [1], den: [0.05, 1, 0], source: "step test"}
use: ct_tf
use_reason: the only form there is
provenance: "a new user's first plant"
"""

CONTROLLERS = {"pid": "{family: pid}"}


def _spec(family: str, plant: str = "motor-stage") -> str:
    return f"""\
plant: {plant}
controller: {CONTROLLERS[family]}
actuator: {{min: -12 V, max: 12 V}}
requirements:
  overshoot_max: 10 %
  rise_time_max: 0.1 s
  settling_time_max: 0.3 s
  settling_band: 2 %
  zero_steady_state_error: true
  phase_margin_min: 50 deg
scenarios:
  - {{name: step-1rad, duration: 1 s, reference: [{{at: 0.1 s, value: 1 rad}}]}}
  - {{name: step-0.1rad, duration: 1 s, reference: [{{at: 0.1 s, value: 0.1 rad}}]}}
objective: fastest_settling
"""


@pytest.fixture
def project(tmp_path, monkeypatch):
    root = tmp_path / "motor-project"
    (root / "plants").mkdir(parents=True)
    (root / "specs").mkdir()
    (root / "pyproject.toml").write_text('[project]\nname = "motor"\nversion = "0.1.0"\n')
    (root / "plants" / "motor-stage.yaml").write_text(MOTOR)
    monkeypatch.chdir(root)
    return root


def test_a_project_lists_and_finds_its_own_plants_by_name_and_by_path(project, capsys):
    """(Compiling and verifying one spec per family in such a project is tests/test_readme.py: the README's project.)"""
    (project / "specs" / "by-name.yaml").write_text(_spec("pid"))
    (project / "specs" / "by-path.yaml").write_text(_spec("pid", "../plants/motor-stage.yaml"))
    for s in ("specs/by-name.yaml", "specs/by-path.yaml"):
        assert main(["explain", s, "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["members"] == ["motor-stage"]
    assert main(["plants"]) == 0
    out = capsys.readouterr().out
    assert f"project {project / 'plants'}" in out and "library " in out.splitlines()[0]
    line = next(ln for ln in out.splitlines() if ln.startswith("motor-stage "))
    assert " project " in line
    assert any(ln.startswith("ipmc1-position ") and " library " in ln for ln in out.splitlines())


def test_plant_folders_from_the_project_table_and_synth_plants_adds_without_hiding(project, tmp_path, monkeypatch,
                                                                                   capsys):
    shutil.move(project / "plants", project / "models")
    (project / "pyproject.toml").write_text('[project]\nname = "motor"\n\n[tool.synth]\nplants = ["models"]\n')
    extra = tmp_path / "more"
    extra.mkdir()
    (extra / "motor-stage-b.yaml").write_text(MOTOR.replace("name: motor-stage", "name: motor-stage-b"))
    monkeypatch.setenv("SYNTH_PLANTS", str(extra))
    assert main(["plants", "--json"]) == 0
    got = {p["name"]: p["origin"] for p in json.loads(capsys.readouterr().out)}
    assert got["motor-stage"] == "project" and got["motor-stage-b"] == "SYNTH_PLANTS"
    assert got["ipmc-interval"] == "library"  # the library stays: robust --perturb interval still finds it
    (project / "specs" / "m.yaml").write_text(_spec("pid", "motor-stage-b"))
    assert main(["explain", "specs/m.yaml"]) == 0


def test_two_files_with_one_plant_name_is_an_error_naming_both(project, capsys):
    shutil.copy(Path(__file__).resolve().parents[1] / "plants" / "ipmc1-position.yaml", project / "plants")
    f = project / "plants" / "ipmc1-position.yaml"
    f.write_text(f.read_text() + "\n# our own copy\n")
    (project / "specs" / "x.yaml").write_text(_spec("pid", "ipmc1-position").replace("rad", "mm"))
    code = main(["explain", "specs/x.yaml"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "defined twice" in err and str(f) in err and "library" in err


def test_a_plant_path_may_not_leave_the_project_root(project, tmp_path, capsys):
    (tmp_path / "outside.yaml").write_text(MOTOR.replace("name: motor-stage", "name: outside"))
    (project / "specs" / "x.yaml").write_text(_spec("pid", "../../outside.yaml"))
    code = main(["explain", "specs/x.yaml"])
    err = capsys.readouterr().err
    assert code == 2 and f"leaves the project root ({project})" in err and "x.yaml:1:" in err


def test_without_a_project_a_plant_path_stays_in_the_spec_directory(tmp_path, monkeypatch, capsys):
    here = tmp_path / "loose"
    (here / "specs").mkdir(parents=True)
    (here / "motor-stage.yaml").write_text(MOTOR)
    (here / "specs" / "x.yaml").write_text(_spec("pid", "../motor-stage.yaml"))
    monkeypatch.chdir(here)
    assert not any((d / "pyproject.toml").exists() for d in (here, *here.parents))
    code = main(["explain", "specs/x.yaml"])
    err = capsys.readouterr().err
    assert code == 2 and "leaves the spec's directory" in err and "no pyproject.toml" in err
