"""Spec compliance in any repository's CI: ``pytest --synth specs/`` collects spec files as tests.

Off unless ``--synth`` is given (the plugin is registered through the ``pytest11`` entry point
when synth is installed). Every YAML file under the given paths that is a spec (it names a
``plant:`` or ``plants:``) becomes one test file: one item per requirement its committed lock
records, and one for the lock as a whole; each checks the lock as ``synth verify`` does (the
controller rebuilt from the lock and verified again, without re-solving), once per spec.
A requirement fails with its re-verified value and its limit; a spec or plant edited since
the lock was written fails every item with "spec changed since the lock was written:
recompile"; an invalid spec is one failed item with its file:line, not a collection error.
The lock of ``specs/x.yaml`` is ``controllers/x.json`` of the spec's project root (the
nearest directory above it with a ``pyproject.toml``), or of ``--synth-controllers DIR``.
``--synth-recorded-members`` checks the uncertainty sets by their recorded members, as ``synth verify
--recorded-members`` does (:func:`synth.verify.montecarlo.recorded_uncertainty`).
"""
from __future__ import annotations

from pathlib import Path

import pytest

__all__ = ["pytest_addoption", "pytest_collect_file"]


def pytest_addoption(parser):
    g = parser.getgroup("synth", "spec compliance (synth)")
    g.addoption("--synth", action="store_true", default=False,
                help="collect synth spec files (*.yaml) as tests: each committed lock re-verified")
    g.addoption("--synth-controllers", default=None, metavar="DIR",
                help="directory of the lock certificates (default: controllers/ of each spec's project root)")
    g.addoption("--synth-recorded-members", action="store_true", default=False,
                help="check the uncertainty sets' recorded members instead of simulating each again (as synth "
                     "verify --recorded-members)")


def _is_spec(path: Path) -> bool:
    """A YAML mapping with a top-level plant: or plants: key (plant files and sequences are not specs)."""
    try:
        head = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return False
    keys = {ln.split(":", 1)[0] for ln in head.splitlines() if ln and not ln[0].isspace() and ":" in ln
            and not ln.startswith("#")}
    return bool(keys & {"plant", "plants"}) and "published" not in keys and "kind" not in keys


def pytest_collect_file(parent, file_path):
    if not parent.config.getoption("synth"):
        return None
    if file_path.suffix in (".yaml", ".yml") and _is_spec(file_path):
        return SpecFile.from_parent(parent, path=file_path)
    return None


class SynthFailure(Exception):
    """A requirement or lock that does not hold (reported without a traceback)."""


class SpecFile(pytest.File):
    """One spec: its items are the requirements of its committed lock."""

    def _lock_path(self) -> Path:
        from .project import find_root
        d = self.config.getoption("synth_controllers")
        if d is None:
            root = find_root(self.path.parent)
            d = (root if root is not None else self.path.parent) / "controllers"
        return Path(d) / f"{self.path.stem}.json"

    def collect(self):
        from .certificate import read_certificate
        from .errors import InputError
        from .spec.load import load_problem
        self._check = None
        try:
            self.problem = load_problem(self.path)
        except InputError as exc:
            yield SynthItem.from_parent(self, name="spec", failure=f"invalid spec: {exc}")
            return
        lock = self._lock_path()
        if not lock.is_file():
            yield SynthItem.from_parent(self, name="lock", failure=f"no certificate {lock}: run 'synth compile "
                                                                   f"{self.path}' and commit it")
            return
        try:
            self.cert = read_certificate(lock)
        except InputError as exc:
            yield SynthItem.from_parent(self, name="lock", failure=str(exc))
            return
        self.lock = lock
        ver = self.cert.get("verification") or {}
        for s in ver.get("scenarios", []):
            for r in s["requirements"]:
                step = f" step {r['step']}" if r.get("step") is not None else ""
                yield SynthItem.from_parent(self, name=f"{s['name']}{step}: {r['name']}",
                                            key=(s["name"], r["name"], r.get("step")))
        for r in (ver.get("frequency") or {}).get("requirements", []):
            where = f"loop@{r['plant']}" if r.get("plant") else "loop"
            yield SynthItem.from_parent(self, name=f"{where}: {r['name']}", key=("loop", r["name"], r.get("plant")))
        yield SynthItem.from_parent(self, name="lock")

    def check(self):
        """The re-verification of the lock, done once for every item of this spec."""
        if self._check is None:
            from .lock import check_certificate
            members = "recorded" if self.config.getoption("synth_recorded_members") else "simulated"
            # as synth verify: no step times are read, so an MPC runs its compiled loop
            self._check = check_certificate(self.problem, self.cert, members=members, timed=False)
        return self._check


class SynthItem(pytest.Item):
    """One requirement of a spec's lock (or the lock itself), checked as ``synth verify`` does."""

    def __init__(self, *, failure: str | None = None, key: tuple | None = None, **kw):
        super().__init__(**kw)
        self.failure, self.key = failure, key

    def runtest(self):
        if self.failure:
            raise SynthFailure(self.failure)
        spec: SpecFile = self.parent
        res = spec.check()
        changed = [m for m in res.messages if "changed since" in m]
        if changed:
            raise SynthFailure(f"spec changed since the lock was written: recompile ({'; '.join(changed)})")
        if self.key is None:
            if not res.ok:
                raise SynthFailure(f"{spec.lock}: " + "; ".join(res.messages))
            return
        ver = res.verification
        if self.key[0] == "loop":
            found = [r for r in ver.frequency_requirements if r.name == self.key[1] and r.plant == self.key[2]]
        else:
            found = [r for s in ver.scenarios if s.name == self.key[0] for r in s.requirements
                     if r.name == self.key[1] and r.step == self.key[2]]
        if not found:
            raise SynthFailure(f"{self.name}: not checked by the spec any more: recompile")
        r = found[0]
        declared = set(spec.problem.expect_infeasible)
        if not r.passed and r.excused_by not in declared:
            rel = "<=" if r.kind == "max" else ">="
            raise SynthFailure(f"{r.name} = {r.value:.6g} {r.unit}, limit {rel} {r.limit:g} {r.unit}"
                               + (f" ({r.detail})" if r.detail else ""))
        moved = [m for m in res.messages if m.startswith(f"{self.key[0]}: {self.key[1]} re-simulated")]
        if moved:
            raise SynthFailure("; ".join(moved))

    def repr_failure(self, excinfo):
        if isinstance(excinfo.value, SynthFailure):
            return f"{self.path}: {self.name}: {excinfo.value}"
        return super().repr_failure(excinfo)

    def reportinfo(self):
        return self.path, None, f"synth {self.path.name}::{self.name}"
