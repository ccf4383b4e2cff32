"""The gripper sequence: committed controllers run through approach, touch, grasp, hold and release."""
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter

from synth.cli import main
from synth.plant.library import load_plant

ROOT = Path(__file__).resolve().parents[1]
SEQ = ROOT / "sequences" / "gripper-pick-and-place.yaml"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("seq")
    code = main(["sequence", str(SEQ.relative_to(ROOT)), "--out", str(out)])
    cert = json.loads((out / SEQ.stem / "sequence.json").read_text())
    return code, cert, out / SEQ.stem


def test_sequence_is_verified_for_every_finger_and_phase(run):
    code, cert, _ = run
    assert code == (0 if cert["passed"] else 1)
    assert len(cert["fingers"]) == 3
    for f in cert["fingers"]:
        names = {r["name"] for r in f["requirements"]}
        for must in ("approach.contact_time", "touch.settling_time", "grasp.overshoot", "hold.force_error",
                     "hold.contact_kept", "release.unload_time", "release.settling_time", "release.contact_lost",
                     "switch.voltage_jump"):
            assert must in names, (f["name"], must)
        assert f["passed"] == all(r["passed"] for r in f["requirements"])
    assert cert["passed"] == (all(f["passed"] for f in cert["fingers"])
                              and all(r["passed"] for r in cert["gripper_requirements"]))
    assert cert["passed"], [(f["name"], [r["name"] for r in f["requirements"] if not r["passed"]])
                            for f in cert["fingers"]]


def test_sequence_csv_recomputed_from_the_published_models(run):
    _, cert, out = run
    for f in cert["fingers"]:
        d = np.genfromtxt(out / f["csv"], delimiter=",", names=True)
        gp, gf = load_plant(f["position_plant"]), load_plant(f["force_plant"])
        u = d["u"]
        assert u.min() >= -3 - 1e-12 and u.max() <= 3 + 1e-12
        free = lfilter(gp.num, gp.den, np.concatenate([[0.0], u[:-1]]))
        assert np.allclose(free, d["free_deflection"], atol=1e-7)
        c = d["contact"].astype(bool)
        kc = int(np.argmax(c))
        assert free[kc] >= f["object_at"] - 1e-12 and np.all(free[:kc][d["t"][:kc] < 12] < f["object_at"])
        lost = kc + int(np.argmin(c[kc:]))
        f_model = lfilter(gf.num, gf.den, np.concatenate([[0.0], (u[kc:] - u[kc - 1])[:-1]]))
        assert np.allclose(d["force"][kc:lost], np.maximum(f_model[: lost - kc], 0), atol=1e-9)
        assert np.allclose(d["position"][kc:lost], f["object_at"])
        sw = np.flatnonzero(np.diff(d["mode"]) != 0) + 1
        assert len(sw) == 2 and np.all(np.abs(u[sw] - u[sw - 1]) <= 0.05)


def test_bad_sequence_is_a_located_error(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    text = SEQ.read_text().replace("approach_to: 0.25 mm", "approach_to: 0.1 mm").replace("specs/", str(ROOT / "specs") + "/")
    bad.write_text(text)
    code = main(["sequence", str(bad), "--out", str(tmp_path / "o"), "--controllers", str(ROOT / "controllers")])
    err = capsys.readouterr().err
    assert code == 2 and "must lie beyond" in err and "bad.yaml:" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_spec_given_to_sequence_says_what_to_run(tmp_path, capsys):
    code = main(["sequence", "specs/ipmc1-position-pid.yaml", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "is a spec, not a gripper sequence" in err and "synth compile" in err


# --- any family, per finger and per loop --------------------------------------------------------------------
FAMILY_SEQS = {"lqr": ROOT / "sequences" / "gripper-pick-and-place-lqr.yaml",
               "mpc": ROOT / "sequences" / "gripper-pick-and-place-mpc.yaml",
               "best": ROOT / "sequences" / "gripper-pick-and-place-best.yaml"}


@pytest.fixture(scope="module")
def family_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("seqfam")
    code = main(["sequence", *(str(p.relative_to(ROOT)) for p in FAMILY_SEQS.values()), "--out", str(out)])
    return code, {fam: json.loads((out / p.stem / "sequence.json").read_text()) for fam, p in FAMILY_SEQS.items()}


def test_the_best_ranked_sequence_runs_the_ranking_choice_of_every_loop(family_runs):
    """gripper-pick-and-place-best.yaml names, per finger and loop, the design the index ranks first (the rule:
    pass, then the gain +/-20 % yield's lower bound, then worst settling), and it passes, bumpless."""
    from synth.report.ranking import plant_groups, valid_yields
    from synth.yamlio import read_yaml
    locks = {p.stem: json.loads(p.read_text()) for p in (ROOT / "controllers").glob("*.json")}
    groups, _ = plant_groups(locks, valid_yields(ROOT / "controllers"))
    first = {g["plant"]: g["rows"][0]["name"] for g in groups}
    doc = read_yaml(FAMILY_SEQS["best"], ValueError)
    for f in doc["fingers"]:
        for loop in ("position", "force"):
            assert Path(f[f"{loop}_spec"]).stem == first[f["plants"][loop]], (f["name"], loop)
    code, certs = family_runs
    cert = certs["best"]
    assert code == 0 and cert["passed"]
    for f in cert["fingers"]:
        for sw in f["metrics"]["switches"]:
            # into a PID or an LQR, and into an MPC whose closed form meets no bound there, the take-over is
            # bumpless to rounding; finger 3's MPC takes the retract back over with a plan that meets the 3 V bound,
            # so its first move is the QP's (its loop's only QP solves): 2.99 mV, a tenth of the sequence's limit
            qp = (f["metrics"].get("qp") or {}).get(sw["to"], {}).get("qp_solves", 0)
            assert sw["voltage_jump_V"] < (1e-9 if sw["to_family"] != "mpc" or qp == 0 else 5e-3), (f["name"], sw)
        assert all(r["passed"] for r in f["requirements"] if r["name"] == "switch.voltage_jump")


@pytest.mark.parametrize("fam", ["lqr", "mpc"])
def test_all_lqr_and_all_mpc_sequences_pass_with_bumpless_switches(family_runs, fam):
    code, certs = family_runs
    cert = certs[fam]
    assert code == 0 and cert["passed"], [(f["name"], [r["name"] for r in f["requirements"] if not r["passed"]])
                                          for f in cert["fingers"]]
    for i, f in enumerate(cert["fingers"], 1):
        force = fam  # every loop of every finger an LQR, or every loop an MPC
        assert (f["position_family"], f["force_family"]) == (fam, force)
        assert f["position_controller"].endswith(f"ipmc{i}-position-{fam}.json")
        assert f["force_controller"].endswith(f"ipmc{i}-force-{force}.json")
        sw = f["metrics"]["switches"]
        assert [(s["from_family"], s["to_family"]) for s in sw] == [(fam, force), (force, fam)]
        # into the force loop and back into the position loop, each an LQR (integrator, observer) or an MPC
        # (disturbance estimate, plan): a linear law, unsaturated, takes over to rounding
        assert f["metrics"]["switch_jump_max_V"] < 1e-9
        assert all(r["passed"] for r in f["requirements"] if r["name"] == "switch.voltage_jump")
        if fam == "mpc":
            assert set(f["metrics"]["qp"]) == {"position", "force"}


def _bad(tmp_path, capsys, edit, controllers=ROOT / "controllers"):
    """Run the all-PID sequence after ``edit(text) -> text``; (exit code, stderr, the sequence's lines)."""
    bad = tmp_path / "bad.yaml"
    text = edit(SEQ.read_text().replace("specs/", str(ROOT / "specs") + "/"))
    bad.write_text(text)
    code = main(["sequence", str(bad), "--out", str(tmp_path / "o"), "--controllers", str(controllers)])
    err = capsys.readouterr().err
    assert "Traceback" not in err and not (tmp_path / "o").exists()
    return code, err, text.splitlines()


def _line_of(lines, needle, after=0):
    return next(i for i, ln in enumerate(lines, 1) if i > after and needle in ln)


@pytest.mark.parametrize("edit, needle, message", [
    # a position controller in the force phases
    (lambda s: s.replace("ipmc2-force-pid.yaml", "ipmc2-position-pid.yaml"), "ipmc2-position-pid.yaml\n",
     "is a position controller"),
    # a controller of another finger's plant
    (lambda s: s.replace("ipmc1-position-pid.yaml", "ipmc3-position-pid.yaml"), "ipmc3-position-pid.yaml",
     "not finger1's position plant ipmc1-position"),
    # the MPC's QP bounds the voltage to its spec's limits
    (lambda s: s.replace("ipmc3-position-pid.yaml", "ipmc3-position-mpc.yaml").replace("min: -3 V, max: 3 V",
                                                                                       "min: -2.5 V, max: 2.5 V"),
     "ipmc3-position-mpc.yaml", "must be the same"),
])
def test_a_controller_that_does_not_fit_its_finger_or_loop_is_a_located_error(tmp_path, capsys, edit, needle, message):
    code, err, lines = _bad(tmp_path, capsys, edit)
    line = next(i for i, ln in enumerate(lines, 1) if needle.rstrip("\n") in ln and
                (not needle.endswith("\n") or "force_spec" in ln))
    assert code == 2 and message in err and f"bad.yaml:{line}:" in err, err


def test_a_spec_without_a_committed_certificate_is_a_located_error(tmp_path, capsys):
    empty = tmp_path / "controllers"
    empty.mkdir()
    code, err, lines = _bad(tmp_path, capsys, lambda s: s, controllers=empty)
    assert code == 2 and "no committed controller" in err and f"bad.yaml:{_line_of(lines, 'position_spec')}:" in err


def test_a_failed_certificate_is_a_located_error(tmp_path, capsys):
    locks = tmp_path / "controllers"
    locks.mkdir()
    for p in (ROOT / "controllers").glob("ipmc*-p*.json"):
        (locks / p.name).write_text(p.read_text())
    for p in (ROOT / "controllers").glob("ipmc*-force-pid.json"):
        cert = json.loads(p.read_text())
        if p.name == "ipmc2-force-pid.json":  # as a lock of a design that fails its spec records it
            cert["verdict"], cert["passed"] = "fail", False
        (locks / p.name).write_text(json.dumps(cert))
    code, err, lines = _bad(tmp_path, capsys, lambda s: s, controllers=locks)
    finger2 = _line_of(lines, "name: finger2")
    assert code == 2 and "fails its spec" in err and f"bad.yaml:{_line_of(lines, 'force_spec', finger2)}:" in err, err


def test_approach_ramp_must_end_before_the_grasp(tmp_path, capsys):
    code, err, _ = _bad(tmp_path, capsys, lambda s: s.replace("  approach_to:", "  approach_ramp: 11 s\n  approach_to:"))
    assert code == 2 and "approach_ramp" in err and "bad.yaml:" in err


def _delayed_spec(tmp_path, stem):
    """specs/<stem>.yaml with one sample of computation delay, and a lock for it (the committed design, its
    record of the delay and of the new spec's hash): a controller computed on a rig with that delay."""
    from synth.spec.load import load_problem
    spec = tmp_path / "specs" / f"{stem}-cd1.yaml"
    spec.parent.mkdir(exist_ok=True)
    spec.write_text((ROOT / "specs" / f"{stem}.yaml").read_text().replace("\nactuator:", "\ncomputation_delay: 1 sample\nactuator:", 1))
    cert = json.loads((ROOT / "controllers" / f"{stem}.json").read_text())
    cert["spec_sha256"], cert["computation_delay_samples"] = load_problem(spec).spec_sha256, 1
    locks = tmp_path / "controllers"
    locks.mkdir(exist_ok=True)
    (locks / f"{stem}-cd1.json").write_text(json.dumps(cert))
    for p in (ROOT / "controllers").glob("ipmc*.json"):
        if not (locks / p.name).exists():
            (locks / p.name).write_text(p.read_text())
    return spec, locks


def test_a_finger_whose_two_specs_declare_different_computation_delays_is_a_located_error(tmp_path, capsys):
    spec, locks = _delayed_spec(tmp_path, "ipmc1-force-pid")
    code, err, lines = _bad(tmp_path, capsys, lambda s: s.replace(str(ROOT / "specs/ipmc1-force-pid.yaml"), str(spec)),
                            controllers=locks)
    assert code == 2 and "computation delay of 1 samples" in err and "one delay" in err
    assert f"bad.yaml:{_line_of(lines, 'force_spec')}:" in err


def test_the_specs_computation_delay_is_in_the_sequences_loop(tmp_path):
    """Both specs of a finger declare one sample: the strip receives u_{k-1} in either mode (the CSV's free
    deflection is the plant file's model driven by u two samples back: one of the model, one of the rig)."""
    specs = {loop: _delayed_spec(tmp_path, f"ipmc1-{loop}-pid") for loop in ("position", "force")}
    text = SEQ.read_text().replace("specs/ipmc1-position-pid.yaml", str(specs["position"][0])) \
        .replace("specs/ipmc1-force-pid.yaml", str(specs["force"][0]))
    lines = text.splitlines()
    k2 = _line_of(lines, "name: finger2")
    k_act = _line_of(lines, "actuator:")
    seq = tmp_path / "delayed.yaml"
    seq.write_text("\n".join(lines[:k2 - 1] + lines[k_act - 1:]) + "\n")  # finger1 alone
    code = main(["sequence", str(seq), "--out", str(tmp_path / "o"), "--controllers", str(tmp_path / "controllers")])
    cert = json.loads((tmp_path / "o" / "delayed" / "sequence.json").read_text())
    assert code in (0, 1) and [f["computation_delay_samples"] for f in cert["fingers"]] == [1]
    f = cert["fingers"][0]
    assert f["position_plant_model"]["den"] == load_plant("ipmc1-position").den.tolist()  # the strip, no rig delay
    d = np.genfromtxt(tmp_path / "o" / "delayed" / "finger1.csv", delimiter=",", names=True)
    gp = load_plant("ipmc1-position")
    free = lfilter(gp.num, gp.den, np.concatenate([[0.0, 0.0], d["u"][:-2]]))
    assert np.allclose(free, d["free_deflection"], atol=1e-7)
    sw = np.flatnonzero(np.diff(d["mode"]) != 0) + 1
    assert len(sw) == 2 and np.all(np.abs(d["u"][sw] - d["u"][sw - 1]) <= 0.05)
