"""Atomic writes: a failure or an interrupt leaves the previous output and no temporary files."""
import os
import signal
import subprocess
import sys
import time

import pytest

from synth.report.files import staged_directory, write_text_atomic


def test_atomic_write_replaces_whole_file(tmp_path):
    p = tmp_path / "a.json"
    write_text_atomic(p, "one")
    write_text_atomic(p, "two")
    assert p.read_text() == "two"
    assert os.listdir(tmp_path) == ["a.json"]


def test_staged_directory_keeps_old_output_on_interrupt(tmp_path):
    final = tmp_path / "out"
    final.mkdir()
    (final / "controller.json").write_text("old")
    with pytest.raises(KeyboardInterrupt):
        with staged_directory(final) as tmp:
            (tmp / "controller.json").write_text("half")
            raise KeyboardInterrupt
    assert (final / "controller.json").read_text() == "old"
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_sigterm_during_compile_leaves_no_partial_files(tmp_path):
    out = tmp_path / "build"
    ctl = tmp_path / "controllers"
    proc = subprocess.Popen([sys.executable, "-m", "synth.cli", "compile", "specs/ipmc1-position-pid.yaml",
                             "--out", str(out), "--controllers", str(ctl)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    time.sleep(4.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    assert b"Traceback" not in err
    leftovers = [p for p in tmp_path.rglob("*") if p.name.startswith(".") or p.suffix == ".tmp"]
    assert leftovers == []
    assert not ctl.exists() or list(ctl.iterdir()) == []
