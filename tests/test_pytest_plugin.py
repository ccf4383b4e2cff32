"""`pytest --synth specs/` in a repository that is not this one: collects, passes, fails naming what broke.

The plugin is the installed package's pytest11 entry point; it runs here in a pytest subprocess
inside a project directory outside this repository (its own pyproject.toml, specs/, controllers/).
"""
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import synth

ROOT = Path(__file__).resolve().parents[1]


def _pytest(cwd: Path, *args):
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist", *args],
                       cwd=cwd, capture_output=True, text=True, timeout=300)
    return r.returncode, r.stdout + r.stderr


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    root = tmp_path_factory.mktemp("ci-project")
    (root / "pyproject.toml").write_text('[project]\nname = "fingers"\nversion = "0.1.0"\n')
    (root / "specs").mkdir()
    shutil.copy(ROOT / "tests/data/small-pid.yaml", root / "specs" / "finger3.yaml")
    res = synth.compile(root / "specs" / "finger3.yaml", out_dir=root / "build", controllers_dir=root / "controllers")
    assert res.verdict == "pass"
    return root


def test_off_unless_asked(project):
    code, out = _pytest(project, "specs")
    assert code == 5, out  # no tests collected: YAML files are not tests without --synth


def test_the_committed_locks_pass_one_item_per_requirement(project):
    code, out = _pytest(project, "--synth", "specs", "-rA")
    assert code == 0, out
    lock = json.loads((project / "controllers" / "finger3.json").read_text())
    n = sum(len(s["requirements"]) for s in lock["verification"]["scenarios"]) + \
        len(lock["verification"]["frequency"]["requirements"]) + 1
    assert f"{n} passed" in out, out
    assert "finger3.yaml::step-0.3mm step 0: overshoot" in out and "finger3.yaml::loop: phase_margin" in out


def test_what_broke_is_named_a_tightened_spec_a_lock_that_fails_and_an_invalid_spec(project, tmp_path):
    """One pytest run over three broken specs (each failure is its own item, so they do not mask each other)."""
    p = tmp_path / "p"
    shutil.copytree(project, p)
    # 1. finger3b: a copy of the spec with its own lock, then tightened
    shutil.copy(p / "specs" / "finger3.yaml", p / "specs" / "finger3b.yaml")
    shutil.copy(p / "controllers" / "finger3.json", p / "controllers" / "finger3b.json")
    spec = p / "specs" / "finger3b.yaml"
    spec.write_text(spec.read_text().replace("overshoot_max: 20 %", "overshoot_max: 1 %"))
    # 2. finger3: its lock's controller at a twentieth of its gain, far too slow
    f = p / "controllers" / "finger3.json"
    c = json.loads(f.read_text())
    s = c["controller"]["state_space"]
    s["C"] = [0.05 * x for x in s["C"]]
    s["D"] = [0.05 * x for x in s["D"]] if isinstance(s["D"], list) else 0.05 * s["D"]
    f.write_text(json.dumps(c))
    # 3. broken: not a valid spec
    (p / "specs" / "broken.yaml").write_text("plant: ipmc3-position\ncontroler: {family: pid}\n")
    code, out = _pytest(p, "--synth", "specs", "-rf")
    assert code == 1, out
    fails = [ln for ln in out.splitlines() if ln.startswith("FAILED ")]
    b = [ln for ln in fails if "finger3b.yaml" in ln]
    assert b and all("spec changed since the lock was written: recompile" in ln or "finger3b.yaml::" in ln
                     for ln in b), out
    assert "spec changed since the lock was written: recompile" in out
    assert re.search(r"step-0\.3mm step 0: rise_time: rise_time = [\d.]+ s, limit <= 2\.5 s", out), out
    broken = [ln for ln in fails if "broken.yaml" in ln]
    assert len(broken) == 1 and "broken.yaml:2:1" in out and "did you mean 'controller'" in out, out
    assert "error" not in out.splitlines()[-1], out  # failed items, not a collection error


def test_recorded_members_check_the_sets_record_without_simulating_them(tmp_path):
    """A robust spec's lock with one member's model edited: --synth-recorded-members names that member (no member is
    simulated), beside an untouched copy that passes."""
    root = tmp_path / "robust"
    (root / "specs").mkdir(parents=True)
    (root / "controllers").mkdir()
    (root / "pyproject.toml").write_text('[project]\nname = "fingers"\nversion = "0.1.0"\n')
    text = (ROOT / "specs" / "ipmc3-force-robust.yaml").read_text()
    lock = json.loads((ROOT / "controllers" / "ipmc3-force-robust.json").read_text())
    for stem in ("good", "edited"):
        (root / "specs" / f"{stem}.yaml").write_text(text)
    for part in ("specs/ipmc3-force-pid.yaml", "controllers/ipmc3-force-pid.json"):  # its nominal design
        shutil.copy(ROOT / part, root / part)
    (root / "controllers" / "good.json").write_text(json.dumps(dict(lock, spec="specs/good.yaml")))
    member = lock["verification"]["uncertainty"][0]["members"][2]
    member["num"][-1] *= 1.001
    (root / "controllers" / "edited.json").write_text(json.dumps(dict(lock, spec="specs/edited.yaml")))
    code, out = _pytest(root, "--synth", "--synth-recorded-members", "specs", "-k", "lock", "-rA")
    assert code == 1, out
    assert "1 failed, 2 passed" in out, out
    assert f"member {member['member']}'s recorded num is not the model the spec's seed draws" in out, out
