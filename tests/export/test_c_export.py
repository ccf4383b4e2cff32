"""C export of committed linear controllers: it builds, replays the verified run, takes over bumplessly, refuses bad input.

Needs ``cc`` and ``make`` (the export's own Makefile); the generated code is compiled with
-std=c99 -Wall -Wextra -Werror by that Makefile in every test that builds it.
"""
from __future__ import annotations

import contextlib
import ctypes
import io
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from synth.cli import main
from synth.export.c import CFLAGS, _compensated, float_check, prepare, replay
from synth.sim.hybrid import bumpless_state

ROOT = Path(__file__).resolve().parents[2]
PID, LQR = "specs/ipmc3-position-pid.yaml", "specs/ipmc3-position-lqr.yaml"
STEM = {PID: "ipmc3_position_pid", LQR: "ipmc3_position_lqr"}

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="the C export is built with cc and make")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """Both specs exported (double and float, each with --replay) and their scenarios re-simulated by verify --out."""
    base = tmp_path_factory.mktemp("export")
    out = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        mp.delenv("SYNTH_PLANTS", raising=False)
        for spec in (PID, LQR):
            for real in ("double", "float"):
                d = base / real
                argv = ["export", spec, "--lang", "c", "--out", str(d), "--replay"] + (["--float"] if real == "float" else [])
                with contextlib.redirect_stdout(io.StringIO()) as printed:
                    assert main(argv) == 0, f"synth {' '.join(argv)}"
                lines = [x for x in printed.getvalue().splitlines() if x.startswith("  replay ")]
                assert len(lines) == 5 and all(re.search(r"max \|du\| \S+ V over \d+ steps; step [\d.]+ ns median, "
                                                         r"[\d.]+ ns p99, [\d.]+ ns max$", x) for x in lines), lines
                out[spec, real] = d / STEM[spec]
                out[spec, real, "printed"] = printed.getvalue()
            assert main(["verify", spec, "--out", str(base / "csv")]) == 0
            out[spec, "csv"] = sorted((base / "csv" / Path(spec).stem).glob("*.csv"))
    return out


@pytest.mark.parametrize("spec", [PID, LQR])
def test_double_and_float_builds_replay_the_verified_run(exported, spec):
    csvs = exported[spec, "csv"]
    assert len(csvs) == 5
    d = exported[spec, "double"]
    subprocess.run(["make", "-s", "-C", str(d)], check=True)  # the default target: the library
    assert (d / f"lib{STEM[spec]}.a").is_file()
    rep = replay(d, csvs)
    assert rep["scalar"] == "double" and rep["passed"]
    assert [s["name"] for s in rep["scenarios"]] == [p.stem for p in csvs]
    for s, p in zip(rep["scenarios"], csvs):
        assert s["rows"] == len(p.read_text().splitlines()) - 1
        assert s["max_abs_du_V"] <= 1e-9, s
        assert 0 < s["step_ns"]["median"] <= s["step_ns"]["p99"] <= s["step_ns"]["max"]
    repf = replay(exported[spec, "float"], csvs)
    assert repf["scalar"] == "float" and repf["passed"]
    assert 1e-9 < repf["max_abs_du_V"] <= 1e-4  # within the limit, and truly float arithmetic
    # the export-time emulation of the float code is the compiled code's arithmetic, to the bit
    fc = float_check(prepare(spec))
    assert [fc["per_scenario"][s["name"]] for s in repf["scenarios"]] == [s["max_abs_du_V"] for s in repf["scenarios"]]


def test_replay_fails_when_the_c_law_is_not_the_certified_one(exported, tmp_path):
    d = tmp_path / "pid"
    shutil.copytree(exported[PID, "double"], d)
    src = d / f"{STEM[PID]}.c"
    text = src.read_text()
    ki = "30.399766429813496 * x0"
    assert ki in text
    src.write_text(text.replace(ki, "30.399766429813999 * x0"))  # a gain moved by 2e-14 relative
    subprocess.run(["make", "-s", "-C", str(d), "clean"], check=True)
    rep = replay(d, exported[PID, "csv"][:1])
    assert rep["max_abs_du_V"] > 0
    text2 = text.replace(ki, "30.5 * x0")
    src.write_text(text2)
    subprocess.run(["make", "-s", "-C", str(d), "clean"], check=True)
    rep = replay(d, exported[PID, "csv"][:1])
    assert not rep["passed"] and rep["max_abs_du_V"] > 1e-9


def test_cli_replay_fails_when_the_written_law_is_not_the_certified_one(tmp_path, monkeypatch, capsys):
    import synth.export.c as xc
    render = xc.render_c

    def off(src, scalar="double"):  # the integral gain written 1e-6 relative off
        files = render(src, scalar)
        name = f"{src.stem}.c"
        assert "30.399766429813496 * x0" in files[name]
        files[name] = files[name].replace("30.399766429813496 * x0", "30.39979 * x0")
        return files
    monkeypatch.setattr(xc, "render_c", off)
    assert main(["export", PID, "--out", str(tmp_path), "--replay"]) == 1
    assert "replay FAILED: max |du|" in capsys.readouterr().out


@pytest.mark.parametrize("real", ["double", "float"])
def test_header_has_the_exact_api_and_the_provenance(exported, real):
    for spec in (PID, LQR):
        S = STEM[spec]
        h = (exported[spec, real] / f"{S}.h").read_text()
        cert = json.loads((ROOT / "controllers" / f"{Path(spec).stem}.json").read_text())
        assert re.search(r"typedef struct \{ " + real + r" x\[\d+\];.*\} " + S + r"_state;", h)
        proto = [line.split("/*")[0].rstrip() for line in h.splitlines() if "(" in line and line.rstrip().endswith("*/")
                 and S + "_" in line and not line.startswith(" *")]
        pad = real.ljust(6)
        assert proto == [f"void   {S}_init({S}_state *s);",
                         f"void   {S}_init_bumpless({S}_state *s, {real} r, {real} y, {real} u);",
                         f"{pad} {S}_step({S}_state *s, {real} r, {real} y);"]
        for needle in (cert["spec"], cert["spec_sha256"], cert["plant"], "Ts          0.004 s", "verdict     pass",
                       f"family      {cert['controller']['type']}", "r, y in mm", "u in V", "Reentrant"):
            assert needle in h, needle
        mk = (exported[spec, real] / "Makefile").read_text()
        assert f"CFLAGS  = {CFLAGS}" in mk and "-std=c99 -O2 -Wall -Wextra -Werror" in mk
        assert re.search(rf"^all: lib{S}\.a$", mk, re.M) and re.search(r"^replay: ", mk, re.M)
        assert "malloc" not in (exported[spec, real] / f"{S}.c").read_text()


def _shared(export_dir: Path, tmp_path: Path, S: str):
    so = tmp_path / f"lib{S}.so"
    subprocess.run(["cc", *CFLAGS.split(), "-shared", "-fPIC", str(export_dir / f"{S}.c"), "-o", str(so)], check=True)
    return ctypes.CDLL(str(so))


@pytest.mark.parametrize("spec", [PID, LQR])
@pytest.mark.parametrize("real", ["double", "float"])
def test_init_bumpless_takes_over_at_u(exported, tmp_path, spec, real):
    S = STEM[spec]
    src = prepare(spec)
    law = src.law
    lib = _shared(exported[spec, real], tmp_path, S)
    T = ctypes.c_double if real == "double" else ctypes.c_float
    comp = len(_compensated(law, real))  # the float build carries one compensation term per integrator
    assert comp == (1 if real == "float" else 0)

    class State(ctypes.Structure):
        _fields_ = [("x", T * law.n)] + ([("c", T * comp)] if comp else [])

    init, bumpless, step = (getattr(lib, f"{S}_{f}") for f in ("init", "init_bumpless", "step"))
    bumpless.argtypes = [ctypes.POINTER(State), T, T, T]
    step.argtypes = [ctypes.POINTER(State), T, T]
    step.restype = T
    init.argtypes = [ctypes.POINTER(State)]
    init.restype = bumpless.restype = None
    tol = 1e-12 if real == "double" else 1e-5
    s = State()
    for r, y, u in [(0.3, 0.3, 1.2), (-0.2, -0.2, -2.5), (0.0, 0.0, 0.0), (0.6, 0.55, 2.0), (0.1, 0.3, -1.0)]:
        bumpless(ctypes.byref(s), r, y, u)
        want = bumpless_state(law.ss(), np.array([r, y]), u)  # the gripper sequence's switch
        scale = 1e-12 if real == "double" else 1e-5
        assert np.allclose(np.array(s.x[:]), want, rtol=scale, atol=scale * max(1.0, np.abs(want).max()))
        assert abs(step(ctypes.byref(s), r, y) - u) <= tol
        if r == y:  # at rest: the output stays at u
            outs = [step(ctypes.byref(s), r, y) for _ in range(500)]
            assert max(abs(v - u) for v in outs) <= (1e-9 if real == "double" else 1e-4)  # float: its own rounding
        else:  # the integrator moves it, from u
            assert abs(step(ctypes.byref(s), r, y) - u) > tol
    # beyond the limits the first step applies the limit
    bumpless(ctypes.byref(s), 0.2, 0.2, 4.0)
    assert step(ctypes.byref(s), 0.2, 0.2) == 3.0
    # at rest from init, the verified start
    init(ctypes.byref(s))
    assert all(v == 0.0 for v in s.x[:]) and step(ctypes.byref(s), 0.0, 0.0) == 0.0


def test_replay_feeds_the_noisy_measurement_and_reads_stdin(exported, tmp_path):
    # a scenario with measurement noise: the CSV's y is the plant output, the controller saw y + noise
    from synth.report.files import csv_text
    from synth.sim.closedloop import simulate
    src = prepare(PID)
    pr, law = src.problem, src.law
    sc = pr.scenarios[0]
    noise = np.random.default_rng(3).normal(0.0, 0.01, sc.t.size)
    tr = simulate(pr.plant_ss(), law.ss(), sc.t, sc.r, u_limits=(law.u_min, law.u_max), noise=noise,
                  anti_windup=law.Baw)
    cols = {"t": tr.t, "r": tr.r, "y": tr.y, "u": tr.u, "u_cmd": tr.u_cmd}
    plain, noisy = tmp_path / "plain.csv", tmp_path / "noisy.csv"
    plain.write_text(csv_text(cols))
    noisy.write_text(csv_text({**cols, "noise": noise}))
    d = exported[PID, "double"]
    rep = replay(d, [noisy, plain])
    assert rep["scenarios"][0]["max_abs_du_V"] <= 1e-9
    assert rep["scenarios"][1]["max_abs_du_V"] > 1e-3  # without the noise it is not what the controller saw
    subprocess.run(["make", "-s", "-C", str(d), "replay"], check=True)
    run = subprocess.run([str(d / "replay"), "-n", "1"], input=noisy.read_text(), capture_output=True, text=True,
                         check=True)
    assert float(dict(x.split(" ", 1) for x in run.stdout.splitlines())["max_abs_du_V"]) <= 1e-9
    bad = subprocess.run([str(d / "replay")], input="t,r,y\n0,0,0\n", capture_output=True, text=True)
    assert bad.returncode == 2 and "expected t,r,y,u,u_cmd" in bad.stderr


def _refused(capsys, argv, out: Path, needle: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert not out.exists() or not any(p.name.startswith(".") for p in out.iterdir())  # no staging left behind
    return err


def test_mpc_has_no_c_form_and_nothing_is_written(tmp_path, capsys):
    out = tmp_path / "out"
    _refused(capsys, ["export", "specs/ipmc3-position-mpc.yaml", "--out", str(out)], out,
             "no C form for mpc controllers yet")
    assert not out.exists()


def test_one_spec_that_cannot_be_exported_stops_them_all(tmp_path, capsys):
    out = tmp_path / "out"
    (out / STEM[PID]).mkdir(parents=True)
    (out / STEM[PID] / "marker").write_text("an earlier export")
    err = _refused(capsys, ["export", PID, "specs/ipmc3-position-mpc.yaml", "--out", str(out)], out, "nothing was written")
    assert "ipmc3-position-mpc" in err
    assert sorted(p.name for p in out.iterdir()) == [STEM[PID]]
    assert [p.name for p in (out / STEM[PID]).iterdir()] == ["marker"]


def test_spec_without_a_lock(tmp_path, capsys):
    out = tmp_path / "out"
    (tmp_path / "empty").mkdir()
    _refused(capsys, ["export", PID, "--out", str(out), "--controllers", str(tmp_path / "empty")], out,
             "no committed certificate")
    assert not out.exists()
    _refused(capsys, ["export", "specs/no-such-spec.yaml", "--out", str(out)], out, "no such spec file")


def _locks(tmp_path: Path, change) -> Path:
    d = tmp_path / "controllers"
    d.mkdir()
    cert = json.loads((ROOT / "controllers" / "ipmc3-position-pid.json").read_text())
    change(cert)
    (d / "ipmc3-position-pid.json").write_text(json.dumps(cert, indent=2))
    return d


def test_tampered_lock_is_refused(tmp_path, capsys):
    def gain(c):
        c["controller"]["state_space"]["C"][0] *= 1.02  # the integral gain of the realisation, 2 % up
    out = tmp_path / "out"
    err = _refused(capsys, ["export", PID, "--out", str(out), "--controllers", str(_locks(tmp_path, gain))], out,
                   "no longer holds")
    assert "re-simulated" in err
    assert not out.exists()


def test_failed_certificate_is_refused(tmp_path, capsys):
    def fail(c):
        c["verdict"], c["passed"] = "fail", False
    out = tmp_path / "out"
    _refused(capsys, ["export", PID, "--out", str(out), "--controllers", str(_locks(tmp_path, fail))], out,
             "verdict is fail")
    assert not out.exists()


def test_float_is_refused_where_rounding_breaks_the_law(tmp_path, capsys):
    # ipmc2's LQR observer is in controllable canonical form: coefficients of 1e3 cancel to volts
    out = tmp_path / "out"
    err = _refused(capsys, ["export", "specs/ipmc2-position-lqr.yaml", "--float", "--out", str(out)], out,
                   "no float form")
    assert "export it in double" in err
    assert not out.exists()
