"""The bad-input corpus: every malformed spec or plant gets exit 2 and one located, clear message.

Each file in tests/bad_inputs/ starts with ``# expect: <fragment>``: the message must contain
it, name the file and a line, and no traceback may reach the user.
"""
from pathlib import Path

import pytest

from synth.cli import main

CORPUS = sorted((Path(__file__).resolve().parents[1] / "bad_inputs").glob("*.yaml"))


def _expect(path: Path) -> str:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name} lacks its '# expect:' line"
    return first[len("# expect: "):]


@pytest.mark.parametrize("path", CORPUS, ids=[p.stem for p in CORPUS])
def test_bad_input_is_exit_2_with_located_message(path, tmp_path, capsys):
    rel = path.relative_to(Path.cwd())
    code = main(["compile", str(rel), "--out", str(tmp_path / "build"), "--controllers", str(tmp_path / "ctl")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert _expect(path) in err
    assert "Traceback" not in err
    # file:line[:col]: message (the plant's own file for plant errors)
    assert ".yaml:" in err
    assert not (tmp_path / "ctl").exists()


def test_corpus_covers_the_categories():
    names = {p.stem for p in CORPUS}
    for must in ("yaml-syntax", "duplicate-key", "wrong-type", "non-finite", "limits-order", "unknown-plant",
                 "plant-outside-spec-dir", "plant-absolute-path", "plant-existing-file-outside", "plant-zero-numerator",
                     "plant-fractional-delay", "plant-false-integrator", "plant-undeclared-integrator", "unknown-family", "unit-mismatch-force-on-position", "plant-ct-no-disc",
                 "plant-unstable-plant", "plant-improper-plant", "empty-scenarios", "huge-duration", "alias-bomb",
                 "python-tag", "plant-zero-ts"):
        assert must in names


def test_every_error_of_a_file_is_listed_each_with_its_place(tmp_path, capsys):
    plant = tmp_path / "stage.yaml"
    plant.write_text("name: stage\nsample_time: 0.01\npublished:\n  tf: {num: [1], den: [1, -0.5], source: x}\n"
                     "use: tf\nnotse: [a]\n")
    code = main(["plants", str(plant)])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    lines = err.strip().splitlines()
    missing = ("description", "quantity", "input_unit", "output_unit", "use_reason", "provenance")
    for key in missing:
        assert sum(f"missing required key '{key}'" in ln for ln in lines) == 1, (key, err)
    assert any("unknown key 'notse'; did you mean 'notes'?" in ln and f"{plant}:6:" in ln for ln in lines), err
    assert f"({len(missing)} more errors, below)" in lines[0] and len(lines) == len(missing) + 1
