"""The public PID benchmark batch (benchmarks/batch/): one plant per family compiled, the engine at or ahead of classical.

``make bench`` compiles all of it (benchmarks/bench_batch.py; ``--quick``: one plant per family); here
one of them is compiled by ``synth compile`` (locks into tmp_path, never into controllers/), and
each must pass its spec, settle no slower than its classical design (SIMC, AMIGO or MIGO,
computed by make_batch.py without synth) and reach an Ms no higher than the classical Ms
rounded up at the third decimal. The classical design's numbers come from synth's verifier;
they are checked against make_batch.py's own computation (scipy zoh, its own frequency
response), so a wrong classical reference in either fails here too. make_batch.py's own numbers
of the worst-conditioned plant, 1/(s + 1)^8, are checked against python-control's state-space
loop, and its ``--check`` (the committed files against what it writes, by content, numbers to one
unit in their last printed digit) against files edited by one and by two units.
"""
from __future__ import annotations

import math
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT / "benchmarks"))

import bench_batch  # noqa: E402  (benchmarks/ is not a package)

MB = bench_batch._make_batch()
PLANTS = {p["name"]: p for p in MB.PLANTS}


# compiled here: an integrating plant with dead time (one of the eight families);
# every representative is compiled by `benchmarks/bench_batch.py --quick`, all twenty plants by `make bench`
COMPILED = ["int-delay"]


@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("batch")
    res = bench_batch.run(out, jobs=2, stems=COMPILED)
    assert not any((ROOT / "controllers" / f"{r['spec']}.json").exists() for r in res), "a lock left the tmp dir"
    return {r["plant"]: r for r in res}


@pytest.fixture(scope="module")
def built():
    """What make_batch.py writes for the two plants the tests below edit (the whole batch takes seconds more; its
    files are checked against the generator by ``make bench``, ``benchmarks/run.py``)."""
    return _built_for(["nmp-a0.5", "lags-n8"])


def _built_for(names) -> dict:
    keep = [p for p in MB.PLANTS if p["name"] in names]
    saved = MB.PLANTS
    try:
        MB.PLANTS = keep
        return MB.build()
    finally:
        MB.PLANTS = saved


def test_check_detects_a_stale_file(built, tmp_path, monkeypatch, capsys):
    shutil.copytree(MB.HERE, tmp_path / "batch", ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    moved = {tmp_path / "batch" / f.relative_to(MB.HERE): text for f, text in built.items()}
    monkeypatch.setattr(MB, "build", lambda: moved)
    assert MB.main(["--check"]) == 0
    spec = tmp_path / "batch" / "nmp-a0.5-pid.yaml"
    capsys.readouterr()
    spec.write_text(spec.read_text().replace("settling_time_max: 21 s", "settling_time_max: 25 s"))
    assert MB.main(["--check"]) == 1
    out = capsys.readouterr().out
    assert out.count("differs: ") == 1
    assert "nmp-a0.5-pid.yaml: requirements.settling_time_max: number 25 vs 21 (committed vs generated)" in out


def _shift_last_digit(text: str, pattern: str, units: int) -> str:
    """``text`` with the number of ``pattern``'s group moved by ``units`` in its last printed digit."""
    m = re.search(pattern, text)
    assert m, pattern
    digits = len(m.group(1).partition(".")[2])
    moved = f"{float(m.group(1)) + units * 10.0 ** -digits:.{digits}f}"
    return text[:m.start(1)] + moved + text[m.end(1):]


def test_check_tolerates_the_last_printed_digit_only(built, tmp_path, monkeypatch, capsys):
    """--check compares content: one unit in a number's last printed digit passes, two units or a word fail."""
    spec = tmp_path / "lags-n8-pid.yaml"  # --check of this one file (each check of all 40 parses for 0.3 s)
    monkeypatch.setattr(MB, "build", lambda: {spec: built[MB.HERE / spec.name]})
    committed = (MB.HERE / spec.name).read_text()
    # the note's Ms and phase margin, the description's Ms (the patterns allow for a line break anywhere)
    ms = r"evaluation\s+\(scipy\s+zoh,\s+linear\s+loop\):\s+Ms\s+(\d+\.\d+),"
    pm, ms6 = r"phase\s+margin\s+(\d+\.\d+)\s+deg", r"classical\s+design's\s+Ms\s+(\d+\.\d+)\s"
    lines = committed.split("\n")
    assert lines[1] == "description: >-" and lines[2].startswith("  ") and lines[3].startswith("  ")
    rewrapped = "\n".join(lines[:2] + [lines[2] + " " + lines[3].strip()] + lines[4:])  # same folded text
    # what another machine may print: each number one unit off, together, and the folded text wrapped elsewhere
    for text in (_shift_last_digit(committed, ms, 1), _shift_last_digit(committed, pm, -1),
                 _shift_last_digit(_shift_last_digit(_shift_last_digit(rewrapped, ms6, -1), ms, -1), pm, 1)):
        assert text != committed
        spec.write_text(text)
        assert MB.main(["--check"]) == 0, capsys.readouterr().out
    capsys.readouterr()
    for text, where in ((_shift_last_digit(committed, ms, 2), "compare_with.note: number"),
                        (_shift_last_digit(committed, pm, -2), "compare_with.note: number"),
                        (_shift_last_digit(committed, ms6, 2), "description: number"),
                        (committed.replace("2 % settling", "2 % setting"), "compare_with.note: text"),
                        (committed.replace("three independent runs", "two independent runs"), "comments[1]: text")):
        spec.write_text(text)
        assert MB.main(["--check"]) == 1
        out = capsys.readouterr().out
        assert out.count("differs: ") == 1 and f"lags-n8-pid.yaml: {where}" in out, out
    spec.write_text(committed)
    assert MB.main(["--check"]) == 0
    spec.unlink()
    assert MB.main(["--check"]) == 1 and "lags-n8-pid.yaml: missing" in capsys.readouterr().out


@pytest.mark.filterwarnings("ignore:__call__. evaluation above Nyquist")
def test_lags_n8_loop_numbers_agree_with_python_control():
    """make_batch's Ms and PM of 1/(s + 1)^8 under SIMC PI agree with python-control's state-space loop.

    The plant is ill-conditioned as a polynomial (an 8-fold pole at z = e^(-Ts)); python-control
    here builds it as a product of eight first-order state spaces, samples it by zoh and closes the
    loop in state space, independently of make_batch's cascade and (zI - A) solves.
    """
    import control

    p = PLANTS["lags-n8"]
    c, Ts = MB.classical(p), p["Ts"]
    ln = MB.loop_numbers(p, c)
    G = control.ss(control.tf([1.0], [1.0, 1.0]))
    for _ in range(7):
        G = G * control.ss(control.tf([1.0], [1.0, 1.0]))
    Gd = control.c2d(G, Ts, "zoh")
    L = Gd * control.tf(*MB.pid_z(c, Ts), Ts)
    S = control.feedback(1, L)
    assert isinstance(S, control.StateSpace) and S.nstates == 9
    assert np.max(np.abs(control.poles(S))) < 1.0 and ln["stable"]
    f = MB.frequency_grid(Ts)
    z = np.exp(2j * np.pi * f * Ts)
    ms = float(np.max(np.abs(S(z))))  # on make_batch's grid; its refinement between grid points adds ~1e-8 here
    assert ms == pytest.approx(ln["ms"], rel=1e-6)
    # the phase margin at python-control's gain crossover
    lm = np.log(np.abs(L(z)))
    i = int(np.flatnonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))[0])
    fc = brentq(lambda x: float(np.log(np.abs(L(np.exp(2j * np.pi * x * Ts))))), f[i], f[i + 1], xtol=1e-14)
    pm = float(np.remainder(np.degrees(np.angle(L(np.exp(2j * np.pi * fc * Ts)))), 360.0) - 180.0)
    assert pm == pytest.approx(ln["pm"], abs=1e-3)
    # the committed spec prints these numbers to its digits
    spec = (MB.HERE / "lags-n8-pid.yaml").read_text()
    for pattern, value in ((r"classical\s+design's\s+Ms\s+(\d+\.\d+)\s", ms),
                           (r"linear\s+loop\):\s+Ms\s+(\d+\.\d+),", ms), (r"phase\s+margin\s+(\d+\.\d+)\s+deg", pm)):
        printed = re.search(pattern, spec).group(1)
        half = 0.5 * 10.0 ** -len(printed.partition(".")[2])
        assert abs(float(printed) - value) <= half * (1 + 1e-9), (pattern, printed, value)
    assert f"peak_sensitivity_max: {math.ceil(ms * 1000.0) / 1000.0:g}\n" in spec


def test_one_representative_per_family():
    fams = [PLANTS[n]["family"] for n in bench_batch.REPRESENTATIVES]
    assert sorted(fams) == sorted(MB.FAMILIES) and len(set(fams)) == len(fams) == 8


@pytest.mark.parametrize("name", COMPILED)
def test_engine_at_or_ahead_of_classical(rows, name):
    r = rows[name]
    assert r["verdict"] == "pass", r.get("error", r)
    assert r["classical_settling_s"] is not None and math.isfinite(r["classical_settling_s"])
    assert r["settling_s"] <= r["classical_settling_s"], (r["settling_s"], r["classical_settling_s"])
    assert r["ms"] <= bench_batch.ms_rounded(r["classical_ms"]) + 1e-12, (r["ms"], r["classical_ms"])
    assert r["ahead"]
    # the spec's limit is the classical Ms rounded up, as the generator says
    assert r["ms_limit"] == bench_batch.ms_rounded(r["classical_ms"])
    assert r["pm_deg"] >= 45.0


@pytest.mark.parametrize("name", COMPILED)
def test_classical_reference_agrees_with_make_batch(rows, name):
    """synth's verifier and make_batch.py's scipy loop give the classical design the same Ms, PM and settling."""
    p, r = PLANTS[name], rows[name]
    c = MB.classical(p)
    ln = MB.loop_numbers(p, c)
    cl = MB.classical_numbers(p, c)
    assert r["classical_ms"] == pytest.approx(ln["ms"], rel=1e-6)
    assert r["classical_pm_deg"] == pytest.approx(abs(ln["pm"]), abs=1e-3)
    # make_batch reports the first sample inside the band for good; synth interpolates to the band edge
    assert 0.0 <= cl["settling"] - r["classical_settling_s"] <= p["Ts"] + 1e-9
    assert r["rule"] == c["rule"]


def test_table_has_every_plant_and_its_numbers(rows):
    res = [rows[n] for n in COMPILED]
    text = bench_batch.table(res)
    body = [ln for ln in text.splitlines() if ln.startswith("| ") and not ln.startswith("| family")]
    assert len(body) == len(res)
    for r, ln in zip(res, body):
        assert f"| {r['plant']} (" in ln and f"| {r['ratio']:.3g} |" in ln and ln.rstrip().endswith(f"| {r['rule']} |")
    assert f"{len(res)} of {len(res)} plants pass and are at or ahead" in text
