"""The public PID benchmark batch (benchmarks/batch/): one plant per family compiled, the engine at or ahead of classical.

``make bench`` compiles all of it (benchmarks/bench_batch.py); here one plant per family is
compiled in one ``synth compile --jobs 2`` (locks into tmp_path, never into controllers/), and
each must pass its spec, settle no slower than its classical design (SIMC, AMIGO or MIGO,
computed by make_batch.py without synth) and reach an Ms no higher than the classical Ms
rounded up at the third decimal. The classical design's numbers come from synth's verifier;
they are checked against make_batch.py's own computation (scipy zoh, its own frequency
response), so a wrong classical reference in either fails here too.
"""
from __future__ import annotations

import math
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT / "benchmarks"))

import bench_batch  # noqa: E402  (benchmarks/ is not a package)

MB = bench_batch._make_batch()
PLANTS = {p["name"]: p for p in MB.PLANTS}


@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("batch")
    res = bench_batch.run(out, jobs=2, stems=bench_batch.REPRESENTATIVES)
    assert not any((ROOT / "controllers" / f"{r['spec']}.json").exists() for r in res), "a lock left the tmp dir"
    return {r["plant"]: r for r in res}


@pytest.fixture(scope="module")
def built():
    """What make_batch.py writes (computed once: the classical designs and their loops take seconds)."""
    return MB.build()


def test_generated_files_are_current(built, monkeypatch):
    assert len(built) == 2 * len(MB.PLANTS)
    monkeypatch.setattr(MB, "build", lambda: built)
    assert MB.main(["--check"]) == 0


def test_check_detects_a_stale_file(built, tmp_path, monkeypatch, capsys):
    shutil.copytree(MB.HERE, tmp_path / "batch", ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    moved = {tmp_path / "batch" / f.relative_to(MB.HERE): text for f, text in built.items()}
    monkeypatch.setattr(MB, "build", lambda: moved)
    assert MB.main(["--check"]) == 0
    spec = tmp_path / "batch" / "nmp-a0.5-pid.yaml"
    spec.write_text(spec.read_text().replace("settling_time_max: 21 s", "settling_time_max: 25 s"))
    assert MB.main(["--check"]) == 1
    assert "nmp-a0.5-pid.yaml" in capsys.readouterr().out


def test_one_representative_per_family():
    fams = [PLANTS[n]["family"] for n in bench_batch.REPRESENTATIVES]
    assert sorted(fams) == sorted(MB.FAMILIES) and len(set(fams)) == len(fams) == 8


@pytest.mark.parametrize("name", bench_batch.REPRESENTATIVES)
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


@pytest.mark.parametrize("name", bench_batch.REPRESENTATIVES)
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
    res = [rows[n] for n in bench_batch.REPRESENTATIVES]
    text = bench_batch.table(res)
    body = [ln for ln in text.splitlines() if ln.startswith("| ") and not ln.startswith("| family")]
    assert len(body) == len(res)
    for r, ln in zip(res, body):
        assert f"| {r['plant']} (" in ln and f"| {r['ratio']:.3g} |" in ln and ln.rstrip().endswith(f"| {r['rule']} |")
    assert f"{len(res)} of {len(res)} plants pass and are at or ahead" in text
