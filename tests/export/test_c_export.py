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
import sys
from pathlib import Path

import numpy as np
import pytest

from synth.cli import main
from synth.export.c import CFLAGS, _compensated, float_check, prepare, replay
from synth.sim.hybrid import bumpless_state

ROOT = Path(__file__).resolve().parents[2]
PID, LQR = "specs/ipmc3-position-pid.yaml", "specs/ipmc3-position-lqr.yaml"
STEM = {PID: "ipmc3_position_pid", LQR: "ipmc3_position_lqr"}


def _scenarios(spec: str) -> int:
    """How many scenarios the spec's lock verifies (its own and the amplitude checks): each is replayed."""
    return len(json.loads((ROOT / "controllers" / f"{Path(spec).stem}.json").read_text())["verification"]["scenarios"])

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
                assert len(lines) == _scenarios(spec) and all(
                    re.search(r"max \|du\| \S+ V over \d+ steps; step [\d.]+ ns median, [\d.]+ ns p99, [\d.]+ ns max$", x)
                    for x in lines), lines
                out[spec, real] = d / STEM[spec]
                out[spec, real, "printed"] = printed.getvalue()
            assert main(["verify", spec, "--out", str(base / "csv")]) == 0
            out[spec, "csv"] = sorted((base / "csv" / Path(spec).stem).glob("*.csv"))
    return out


@pytest.mark.parametrize("spec", [PID, LQR])
def test_double_and_float_builds_replay_the_verified_run(exported, spec):
    csvs = exported[spec, "csv"]
    assert len(csvs) == _scenarios(spec) == 9  # five scenarios and four amplitude checks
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


def test_one_spec_that_cannot_be_exported_stops_them_all(tmp_path, capsys):
    out = tmp_path / "out"
    (out / STEM[PID]).mkdir(parents=True)
    (out / STEM[PID] / "marker").write_text("an earlier export")
    # the PID has a float form, ipmc2's LQR has none: neither is written
    err = _refused(capsys, ["export", PID, "specs/ipmc2-position-lqr.yaml", "--float", "--out", str(out)], out,
                   "nothing was written")
    assert "ipmc2-position-lqr" in err and "no float form" in err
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


# ----------------------------------------------------------------------------------------------------------
# MPC: OSQP's embedded code of the verified law and synth's wrapper around it
# ----------------------------------------------------------------------------------------------------------
MPC, MPC_1MM = "specs/ipmc3-position-mpc.yaml", "specs/ipmc3-position-mpc-1mm.yaml"
MS, MS_1MM = "ipmc3_position_mpc", "ipmc3_position_mpc_1mm"


@pytest.fixture(scope="module")
def mpc_exported(tmp_path_factory):
    """The ipmc3 MPC exported with --replay (double), and its scenarios re-simulated by verify --out."""
    base = tmp_path_factory.mktemp("mpc-export")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        mp.delenv("SYNTH_PLANTS", raising=False)
        argv = ["export", MPC, "--lang", "c", "--out", str(base / "double"), "--replay"]
        with contextlib.redirect_stdout(io.StringIO()) as printed:
            assert main(argv) == 0, f"synth {' '.join(argv)}"
        assert main(["verify", MPC, "--out", str(base / "csv")]) == 0
    lines = [x for x in printed.getvalue().splitlines() if x.startswith("  replay ")]
    assert len(lines) == _scenarios(MPC) and all(re.search(r"max \|du\| \S+ V over \d+ steps; step [\d.]+ ns median", x)
                                   for x in lines), printed.getvalue()
    return {"dir": base / "double" / MS, "csv": sorted((base / "csv" / Path(MPC).stem).glob("*.csv")),
            "printed": printed.getvalue(), "lock": json.loads((ROOT / "controllers" / f"{Path(MPC).stem}.json").read_text())}


def test_mpc_export_replays_the_verified_run(mpc_exported, tmp_path):
    d, csvs, lock = mpc_exported["dir"], mpc_exported["csv"], mpc_exported["lock"]
    assert len(csvs) == _scenarios(MPC)
    subprocess.run(["make", "-s", "-C", str(d)], check=True)  # the library: synth's wrapper and OSQP's code
    assert (d / f"lib{MS}.a").is_file()
    rep = replay(d, csvs)
    assert rep["family"] == "mpc" and rep["scalar"] == "double" and rep["passed"]
    metrics = {s["name"]: s["metrics"] for s in lock["verification"]["scenarios"]}
    for s, p in zip(rep["scenarios"], csvs):
        m = metrics[s["name"]]
        assert s["rows"] == len(p.read_text().splitlines()) - 1 == s["closed_form"]["rows"] + s["qp"]["rows"]
        assert s["closed_form"]["max_abs_du_V"] <= 1e-9, s  # the same affine map: rounding only
        assert s["outside"] == 0 and s["qp"]["max_ratio"] <= 1.0
        # the C law solves a QP on the samples the verified run did, in as many iterations, and never falls back
        assert (s["qp"]["rows"], s["qp"]["fallback_rows"], s["qp"]["iterations_max"]) == \
            (m["qp_solves"], m["qp_failures"], m["qp_iterations_max"])
        assert 0 < s["step_ns"]["median"] <= s["step_ns"]["p99"] <= s["step_ns"]["max"]
    qp = [s for s in rep["scenarios"] if s["qp"]["rows"]]
    solved = [m["qp_solves"] for m in metrics.values() if m["qp_solves"]]
    assert len(qp) == len(solved) >= 2 and sum(s["qp"]["rows"] for s in qp) == sum(solved)
    # OSQP's embedded code is the verified solver's arithmetic: far inside the bound derived from its tolerances
    assert max(s["qp"]["max_abs_du_V"] for s in qp) <= 1e-9 < min(s["qp"]["tolerance_max_V"] for s in qp) <= 1e-2
    # every sample written out: the QP rows are the lock's count, each with its tolerance
    out = tmp_path / "samples.csv"
    subprocess.run([str(d / "replay"), "-n", "1", "-o", str(out), str(csvs[2])], check=True, capture_output=True)
    rows = out.read_text().splitlines()
    assert rows[0] == "t,u_c,u,qp,iterations,status,fallback,tolerance" and len(rows) == 5002
    cells = [r.split(",") for r in rows[1:]]
    assert sum(int(c[3]) for c in cells) == metrics[csvs[2].stem]["qp_solves"]
    assert all(float(c[7]) == 1e-9 for c in cells if c[3] == "0")
    assert all(float(c[7]) > 1e-9 and int(c[5]) == 1 and int(c[4]) % 25 == 0 for c in cells if c[3] == "1")


def test_mpc_files_api_and_provenance(mpc_exported):
    d, lock = mpc_exported["dir"], mpc_exported["lock"]
    h = (d / f"{MS}.h").read_text()
    proto = [line.split("/*")[0].rstrip() for line in h.splitlines() if "(" in line and line.rstrip().endswith("*/")
             and MS + "_" in line and not line.startswith(" *")]
    assert proto == [f"void   {MS}_init({MS}_state *s);",
                     f"void   {MS}_init_bumpless({MS}_state *s, double r, double y, double u);",
                     f"double {MS}_step({MS}_state *s, double r, double y);"]
    ms = [sc["metrics"] for sc in lock["verification"]["scenarios"]]  # the lock's own counts, amplitude checks included
    for needle in (lock["spec"], lock["spec_sha256"], "verdict     pass", "family      mpc: horizon 50", "r, y in mm",
                   "NOT reentrant", f"one {MS} per", "duals included", "4000 iterations at most", "eps_abs 1e-06",
                   "no adaptive rho, no polishing",
                   f"{sum(m['qp_solves'] for m in ms)} QP solves over the scenarios, at most "
                   f"{max(m['qp_iterations_max'] for m in ms)} iterations, 0 fallbacks",
                   f"{MS}_osqp_*", "Apache-2.0"):
        assert needle in h, needle
    mk = (d / "Makefile").read_text()
    assert f"CFLAGS  = {CFLAGS}" in mk and "OSQP_CFLAGS = -std=c99 " in mk and "-Werror" not in mk.split("OSQP_CFLAGS")[1].splitlines()[0]
    assert re.search(rf"^lib{MS}\.a: {MS}\.o \$\(OSQP_O\)$", mk, re.M) and re.search(r"^replay: ", mk, re.M)
    osqp = d / "osqp"
    assert (osqp / f"{MS}_qp_workspace.c").is_file() and (osqp / "src" / "osqp_api.c").is_file()
    assert not (osqp / "emosqp.c").exists() and not (osqp / "Makefile").exists()  # OSQP's sample and build: not used
    cfg = (osqp / "osqp_configure.h").read_text()
    assert "#define OSQP_EMBEDDED_MODE 1" in cfg and f'#include "{MS}_osqp_names.h"' in cfg and "OSQP_USE_FLOAT" not in cfg
    names = (osqp / f"{MS}_osqp_names.h").read_text()
    assert f"#define osqp_solve {MS}_osqp_osqp_solve" in names and f"#define update_info {MS}_osqp_update_info" in names
    assert not any("autogenerated by OSQP on" in p.read_text() for p in osqp.rglob("*") if p.suffix in (".c", ".h"))
    src = (d / f"{MS}.c").read_text()
    assert "malloc" not in src and "osqp_update_data_vec(&SOLVER, q, OSQP_NULL, OSQP_NULL)" in src
    man = json.loads((d / "export.json").read_text())
    assert man["family"] == "mpc" and man["osqp"]["embedded_mode"] == 1 and man["osqp"]["settings"]["polishing"] is False
    assert man["verified"]["step-plus-0.6mm"] == {"qp_solves": 136, "qp_iterations_max": 50, "qp_failures": 0}
    _certified_rho_is_exported(d, MS, lock)


def _certified_rho_is_exported(d: Path, stem: str, lock: dict) -> float:
    """The export runs OSQP at the lock's rho (law.solver.rho, chosen at design time): header, workspace, manifest."""
    law = lock["controller"]["law"]
    rho = law["solver"]["rho"]
    assert law["embedded"]["rho"]["value"] == rho
    h = (d / f"{stem}.h").read_text()
    flat = re.sub(r"\n \*\s+", " ", h)  # the header's comment with its continuation lines joined
    assert f"fixed rho {rho!r}," in h and "rho         the fewest worst-case iterations on the grid" in h
    assert f"at rho {rho:g} (grid 0.0001, 0.0003, 0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1, 3, 10;" in flat
    ws = (d / "osqp" / f"{stem}_qp_workspace.c").read_text()
    assert f"(OSQPFloat){rho:.20f}," in ws  # OSQP's settings and rho vector, as generated for the certified rho
    man = json.loads((d / "export.json").read_text())
    assert man["osqp"]["settings"]["rho"] == rho
    return rho


def test_an_mpc_whose_certified_rho_is_not_the_default_is_exported_with_it(tmp_path):
    """ipmc1's MPC: rho chosen at design time, not OSQP's default 0.1; the export uses the certified rho."""
    spec = "specs/ipmc1-position-mpc.yaml"
    lock = json.loads((ROOT / "controllers" / "ipmc1-position-mpc.json").read_text())
    assert lock["controller"]["law"]["solver"]["rho"] != 0.1
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["export", spec, "--lang", "c", "--out", str(tmp_path)]) == 0
    d = tmp_path / "ipmc1_position_mpc"
    rho = _certified_rho_is_exported(d, "ipmc1_position_mpc", lock)
    assert "(OSQPFloat)0.10000000000000000555," not in (d / "osqp" / "ipmc1_position_mpc_qp_workspace.c").read_text()
    assert rho != 0.1


_LINK_MAIN = r"""
#include <stdio.h>
#include "@A@.h"
#include "@B@.h"
/* ./both MODE: 0 both controllers interleaved, 1 only A, 2 only B; then A's bumpless take-over */
int main(int argc, char **argv)
{
    @A@_state a;
    @B@_state b;
    int k, mode = argc > 1 ? argv[1][0] - '0' : 0;
    @A@_init(&a);
    @B@_init(&b);
    for (k = 0; k < 400; k++) {
        double y = 0.0015 * k, ua = 0.0, ub = 0.0;
        if (mode != 2) ua = @A@_step(&a, k >= 10 ? 0.6 : 0.0, y);
        if (mode != 1) ub = @B@_step(&b, k >= 10 ? 1.0 : 0.0, y);
        printf("%d %.17g %.17g %d %d\n", k, ua, ub, mode != 2 ? a.qp_iterations : 0, mode != 1 ? b.qp_iterations : 0);
    }
    if (mode == 0) {
        @A@_init_bumpless(&a, 0.2, 0.2, 1.2);
        for (k = 0; k < 50; k++) printf("bumpless %.17g %d\n", @A@_step(&a, 0.2, 0.2), a.qp);
        @A@_init_bumpless(&a, 0.2, 0.2, 4.0);
        printf("beyond %.17g\n", @A@_step(&a, 0.2, 0.2));
    }
    return 0;
}
"""


def test_two_mpc_exports_link_into_one_binary(tmp_path):
    out = tmp_path / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["export", MPC, MPC_1MM, "--lang", "c", "--out", str(out)]) == 0
    for S in (MS, MS_1MM):
        subprocess.run(["make", "-s", "-C", str(out / S)], check=True)
        if shutil.which("nm"):  # every name the library defines is under its prefix: nothing to collide
            nm = subprocess.run(["nm", "-g", "--defined-only", str(out / S / f"lib{S}.a")], capture_output=True,
                                text=True, check=True).stdout
            defined = [ln.split()[2] for ln in nm.splitlines() if len(ln.split()) == 3]
            assert defined and all(n.startswith(S + "_") for n in defined), [n for n in defined if not n.startswith(S)]
    (tmp_path / "both.c").write_text(_LINK_MAIN.replace("@A@", MS).replace("@B@", MS_1MM))
    libs = [str(out / S / f"lib{S}.a") for S in (MS, MS_1MM)]
    whole = ["-Wl,--whole-archive", *libs, "-Wl,--no-whole-archive"] if sys.platform.startswith("linux") else libs
    subprocess.run(["cc", *CFLAGS.split(), f"-I{out / MS}", f"-I{out / MS_1MM}", str(tmp_path / "both.c"), *whole,
                    "-lm", "-o", str(tmp_path / "both")], check=True)
    run = {m: subprocess.run([str(tmp_path / "both"), m], capture_output=True, text=True, check=True).stdout.splitlines()
           for m in "012"}
    rows = [ln.split() for ln in run["0"] if ln[0].isdigit()]
    a_only = [ln.split() for ln in run["1"]]
    b_only = [ln.split() for ln in run["2"]]
    # each controller has its own workspace: interleaved, each gives what it gives alone, to the bit
    assert [(r[1], r[3]) for r in rows] == [(r[1], r[3]) for r in a_only]
    assert [(r[2], r[4]) for r in rows] == [(r[2], r[4]) for r in b_only]
    assert sum(int(r[3]) > 0 for r in rows) > 10 and sum(int(r[4]) > 0 for r in rows) > 10  # both solved QPs
    # bumpless: at rest with r == y the output stays at u; a u beyond the limits is applied at the limit
    bl = [float(ln.split()[1]) for ln in run["0"] if ln.startswith("bumpless")]
    assert len(bl) == 50 and max(abs(v - 1.2) for v in bl) <= 1e-9
    assert all(ln.split()[2] == "0" for ln in run["0"] if ln.startswith("bumpless"))  # the closed form throughout
    assert float(next(ln for ln in run["0"] if ln.startswith("beyond")).split()[1]) == 3.0


def test_mpc_replay_fails_when_the_c_law_is_not_the_certified_one(mpc_exported, tmp_path):
    d = tmp_path / "mpc"
    shutil.copytree(mpc_exported["dir"], d)
    src = d / f"{MS}.c"
    text = src.read_text()
    m = re.search(r"static const double KU\[\d+\]\[\d+\] = \{\n    \{(-?[\d.e+-]+),", text)
    first = m.group(1)
    src.write_text(text.replace("{" + first + ",", "{" + repr(float(first) * (1 + 1e-6)) + ",", 1))
    subprocess.run(["make", "-s", "-C", str(d), "clean"], check=True)
    rep = replay(d, mpc_exported["csv"][2:3])  # a closed-form scenario: the gain moved by 1e-6 relative shows
    assert not rep["passed"] and rep["closed_form_max_abs_du_V"] > 1e-9


def _mpc_locks(tmp_path: Path, change) -> Path:
    d = tmp_path / "controllers"
    d.mkdir()
    cert = json.loads((ROOT / "controllers" / "ipmc3-position-mpc.json").read_text())
    change(cert)
    (d / "ipmc3-position-mpc.json").write_text(json.dumps(cert, indent=2))
    return d


@pytest.mark.parametrize("edit,needle", [
    ("rho", "no longer holds"),         # a weight of the law 10 x: re-simulated, the numbers move
    ("old_law", "recompile with --relock"),  # a lock of the law before the embedded one
    ("fixed_rho_law", "law.embedded.rho is missing"),  # a lock of the law before rho was chosen per design
    ("osqp_rho", "solver.rho is 0.0"),  # OSQP's rho must be positive
    ("fail", "verdict is fail"),
])
def test_bad_mpc_locks_are_refused(tmp_path, capsys, edit, needle):
    def change(c):
        if edit == "rho":
            c["controller"]["rho"] *= 10.0
        elif edit == "old_law":
            c["controller"]["law"]["solver"].update(polishing=True, adaptive_rho=True)
            del c["controller"]["law"]["embedded"]
        elif edit == "fixed_rho_law":
            del c["controller"]["law"]["embedded"]["rho"]
        elif edit == "osqp_rho":
            c["controller"]["law"]["solver"]["rho"] = c["controller"]["osqp_settings"]["rho"] = 0.0
        else:
            c["verdict"], c["passed"] = "fail", False
    out = tmp_path / "out"
    _refused(capsys, ["export", MPC, "--out", str(out), "--controllers", str(_mpc_locks(tmp_path, change))], out, needle)
    assert not out.exists()


def test_mpc_float_is_written_only_within_its_bound(tmp_path, capsys, monkeypatch):
    import synth.export.c as xc
    # the check builds the float law and replays it; here its answer is given, to test what export does with it
    calls = []

    def no(src, scalar="float"):
        calls.append(src.stem)
        return {"passed": False, "max_abs_du_V": 2.6, "scenario": "step-plus-0.6mm", "per_scenario": {},
                "counts_agree": False, "why": "step-plus-0.6mm: 198 QP solves, 82 fallbacks in float; the lock: 278, 0"}
    monkeypatch.setattr(xc, "mpc_float_check", no)
    out = tmp_path / "out"
    err = _refused(capsys, ["export", MPC, "--float", "--out", str(out)], out, "no float form for this mpc")
    assert "82 fallbacks in float" in err and "export it in double" in err and calls == [MS]
    assert not out.exists()


def test_mpc_float_build_replays_within_its_bound(tmp_path):
    """ipmc3's MPC in float (OSQP_USE_FLOAT): built and replayed at export, 1e-5 V from the verified run."""
    out = tmp_path / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(ROOT)
        with contextlib.redirect_stdout(io.StringIO()) as printed:
            assert main(["export", MPC, "--lang", "c", "--float", "--out", str(out)]) == 0
        src = prepare(MPC)
    assert "float" in printed.getvalue()
    assert "#define OSQP_USE_FLOAT" in (out / MS / "osqp" / "osqp_configure.h").read_text()
    h = (out / MS / f"{MS}.h").read_text()
    assert f"float  {MS}_step({MS}_state *s, float r, float y);" in h and "OSQP built with OSQP_USE_FLOAT" in h
    from synth.export.c import replay_exported
    rep = replay_exported(src, out / MS, repetitions=1)
    assert rep["scalar"] == "float" and rep["passed"], rep
    assert 1e-9 < rep["closed_form_max_abs_du_V"] <= 1e-4 and rep["qp_max_abs_du_V"] <= 1e-4
    assert all(s["counts_agree"] for s in rep["scenarios"])


# ------------------------------------------------------------------------------------------------
# a PID with a measurement filter (tests/data/filtered-pid.yaml, compiled here: no committed lock has one)
# ------------------------------------------------------------------------------------------------
FILTERED = "tests/data/filtered-pid.yaml"


def test_filtered_pid_exports_and_replays_the_verified_run(tmp_path):
    """The filter's states are in the C law; the replay (a noisy scenario, fed its noise) is the verified run to
    1e-9 V, and init_bumpless starts the filter at the measurement."""
    import synth
    from synth.export.c import export_c, replay_exported
    ctl = tmp_path / "ctl"
    assert synth.compile(synth.load_spec(FILTERED), out_dir=tmp_path / "b", controllers_dir=ctl).verdict == "pass"
    (src, d), = export_c([FILTERED], tmp_path / "c", controllers=ctl)
    S = src.stem
    assert S == "filtered_pid" and src.law.n in (3, 4)
    h = (d / f"{S}.h").read_text()
    assert "T_f 0.02" in h and "measurement filter stage 1, measurement filter output y_f" in h
    rep = replay_exported(src, d)
    assert rep["passed"] and rep["max_abs_du_V"] <= 1e-9, rep
    assert [s["name"] for s in rep["scenarios"]][0] == "step-noisy"  # fed its noise column (then the amplitude checks)
    lib = _shared(d, tmp_path, S)

    class State(ctypes.Structure):
        _fields_ = [("x", ctypes.c_double * src.law.n)]

    bumpless, step = getattr(lib, f"{S}_init_bumpless"), getattr(lib, f"{S}_step")
    bumpless.argtypes = [ctypes.POINTER(State), ctypes.c_double, ctypes.c_double, ctypes.c_double]
    step.argtypes = [ctypes.POINTER(State), ctypes.c_double, ctypes.c_double]
    step.restype = ctypes.c_double
    s = State()
    for r, y, u in [(0.4, 0.4, 0.2), (0.6, 0.5, 1.0)]:
        bumpless(ctypes.byref(s), r, y, u)
        x = np.array(s.x[:])
        assert np.allclose(x, bumpless_state(src.law.ss(), np.array([r, y]), u), atol=1e-12)
        assert np.allclose(x[-2:], y, atol=1e-12)  # both filter stages at the measurement: no filter transient
        assert abs(step(ctypes.byref(s), r, y) - u) <= 1e-12
        if r == y:
            assert max(abs(step(ctypes.byref(s), r, y) - u) for _ in range(200)) <= 1e-9
