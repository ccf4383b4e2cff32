"""Every YAML, TOML, shell and Python block of the README runs as written.

Each YAML/TOML block names its file on its first line (``# specs/x.yaml``); they are written into
one fresh project directory (a pyproject.toml, plants/, specs/) outside this repository. Shell
blocks then run there line by line, in order, globs expanded as a shell would: ``synth ...``
through the CLI's entry point, ``pytest ...`` as a subprocess (each must exit 0), ``make ...``
(the repository's own two commands) as a dry run of this repository's Makefile, which is what
the suite itself is part of. Python blocks are doctests, run from this repository's root as the
README says. Every spec block is also explained (parsed, checked against its plant, compiled into
its search problem), and every plant block listed.
"""
import doctest
import glob
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from synth.cli import main

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```(\w+)\n(.*?)^```", re.S | re.M)


def _blocks():
    return [(m.group(1), m.group(2)) for m in FENCE.finditer((ROOT / "README.md").read_text())]


def test_every_block_is_one_the_suite_can_run():
    kinds = [k for k, _ in _blocks()]
    assert set(kinds) <= {"sh", "yaml", "toml", "python"}, kinds
    assert "python" in kinds
    for kind, text in _blocks():
        if kind in ("yaml", "toml"):
            first = text.splitlines()[0]
            assert re.match(r"# [\w./-]+\.(yaml|toml)\b", first), f"a {kind} block must name its file: {first!r}"


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    root = tmp_path_factory.mktemp("readme-project")
    files = []
    for kind, text in _blocks():
        if kind in ("yaml", "toml"):
            rel = text.splitlines()[0][2:].split()[0]
            f = root / rel
            assert not f.exists(), f"two README blocks write {rel}"
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_text(text)
            files.append(rel)
    return root, files


def test_the_shell_blocks_run_as_written(project, monkeypatch, capsys):
    root, _ = project
    monkeypatch.chdir(root)
    ran = 0
    for kind, text in _blocks():
        if kind != "sh":
            continue
        for line in text.splitlines():
            cmd = line.split("#", 1)[0].strip()
            if not cmd:
                continue
            argv = [a for w in shlex.split(cmd) for a in (sorted(glob.glob(w)) if "*" in w else [w])]
            if argv[0] == "make":
                r = subprocess.run(["make", "-n", *argv[1:]], cwd=ROOT, capture_output=True, text=True)
                assert r.returncode == 0, (cmd, r.stderr)
            elif argv[0] == "pytest":
                r = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-p", "no:xdist",
                                    *argv[1:]], cwd=root, capture_output=True, text=True, timeout=300)
                assert r.returncode == 0, (cmd, r.stdout[-3000:])
            else:
                assert argv[0] == "synth", cmd
                code = main(argv[1:])
                out = capsys.readouterr()
                assert code == 0, (cmd, out.out[-2000:], out.err[-2000:])
            ran += 1
    assert ran >= 8
    assert (root / "build" / "synth-verify.xml").is_file()
    assert sorted(p.name for p in (root / "controllers").glob("*.json")) == \
        ["motor-lqr.json", "motor-mpc.json", "motor-pid.json"]


def test_every_spec_and_plant_block_is_valid(project, monkeypatch, capsys):
    root, files = project
    monkeypatch.chdir(root)
    specs = [f for f in files if f.endswith(".yaml") and not f.startswith("plants/")]
    plants = [f for f in files if f.startswith("plants/")]
    assert len(specs) >= 4 and plants
    for f in specs:
        assert main(["explain", f]) == 0, (f, capsys.readouterr().err)
    for f in plants:
        assert main(["plants", f]) == 0, (f, capsys.readouterr().err)
    capsys.readouterr()


def test_the_python_blocks_run_as_doctests_from_the_repository_root(monkeypatch):
    monkeypatch.chdir(ROOT)
    blocks = [text for kind, text in _blocks() if kind == "python"]
    parser, runner = doctest.DocTestParser(), doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for i, text in enumerate(blocks):
        test = parser.get_doctest(text, {}, f"README python block {i + 1}", "README.md", 0)
        assert test.examples
        runner.run(test)
    res = runner.summarize(verbose=False)
    assert res.failed == 0 and res.attempted >= 8
