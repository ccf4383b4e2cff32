"""`synth tradeoff`: one requirement swept, every point solved and verified, written as a CSV and a plot."""
import csv

import pytest

from synth.cli import main


def test_a_sweep_of_ms_solves_every_point_and_writes_the_curve(tmp_path, capsys):
    code = main(["tradeoff", "tests/data/small-pid.yaml", "--vary", "peak_sensitivity_max", "--from", "1.4",
                 "--to", "2", "--points", "2", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0, out
    rows = list(csv.DictReader(open(tmp_path / "small-pid-peak_sensitivity_max.csv")))
    assert [float(r["value"]) for r in rows] == [1.4, 2.0]
    for r in rows:
        assert r["verdict"] == "pass" and float(r["achieved"]) <= float(r["value"]) + 1e-12
        assert 0 < float(r["yield_lower_bound"]) <= 1 and r["yield_set"] == "gain+-20pct"
    # a looser Ms can only let the search go at least as fast (within its 1 % of noise)
    assert float(rows[1]["objective"]) <= 1.01 * float(rows[0]["objective"])
    assert (tmp_path / "small-pid-peak_sensitivity_max.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("args, fragment", [
    (["--vary", "peak_sensitivity", "--from", "1.2", "--to", "2"], "did you mean 'peak_sensitivity_max'?"),
    (["--vary", "peak_sensitivity_max", "--from", "0.5", "--to", "2"], "leave its domain"),
    (["--vary", "overshoot_max", "--from", "5", "--to", "120"], "leave its domain (0, 100) %"),
    (["--vary", "gain", "--from", "0", "--to", "100"], "a percentage in [0, 100)"),
    (["--vary", "phase_margin_min", "--from", "40", "--to", "60", "--points", "1"], "at least 2 points"),
])
def test_bad_sweeps_are_exit_2_and_write_nothing(tmp_path, capsys, args, fragment):
    code = main(["tradeoff", "tests/data/small-pid.yaml", *args, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and fragment in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()
