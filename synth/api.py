"""synth from Python: load a spec, compile it, get the controller as python-control objects, verify a lock.

The command line is a thin layer over these functions. Nothing here writes a file unless asked
(``out_dir``), and every result is plain data: the typed certificate
(:class:`synth.certificate.Certificate`), numpy arrays, python-control systems.

>>> import synth
>>> spec = synth.load_spec("specs/ipmc3-position-pid.yaml")
>>> spec.plant.name, spec.problem.Ts
('ipmc3-position', 0.004)
>>> result = synth.verify_certificate("controllers/ipmc3-position-pid.json")
>>> result.ok, result.verdict
(True, 'pass')
>>> K = result.controller.to_control()           # u = K [r; y], the verified law's linear part
>>> K.input_labels, K.output_labels, K.dt
(['r', 'y'], ['u'], 0.004)
>>> G = synth.load_plant("ipmc3-position").to_control()
>>> round(float(G.dcgain()), 4)
0.2252
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .certificate import Certificate, read_certificate, validate_certificate
from .errors import InputError
from .lock import LockCheck, LockDecision, check_certificate, read_lock
from .plant.library import load_plant as _load_plant
from .plant.model import Plant
from .problem import DesignProblem
from .project import find_root, plant_folders
from .sim.closedloop import DiscreteSS, two_input
from .spec.load import load_problem

__all__ = ["SpecFile", "PlantModel", "Controller", "CompileResult", "VerifyResult", "load_spec", "load_plant",
           "compile", "verify_certificate", "verify_spec"]


@dataclass(frozen=True)
class SpecFile:
    """A spec read, checked against its plants and resolved into its design problem.

    Attributes
    ----------
    path : Path
        The spec file.
    problem : DesignProblem
        What the spec compiles into: plants, requirements, sampled scenarios (t in s, r in the
        plant's output unit), actuator limits (V), controller configuration.
    """

    path: Path
    problem: DesignProblem

    @property
    def plant(self) -> Plant:
        """The nominal plant (the model a model-based controller carries inside)."""
        return self.problem.plant

    @property
    def family(self) -> str:
        """The controller family: ``pid``, ``lqr`` or ``mpc``."""
        return self.problem.controller.family


@dataclass(frozen=True)
class PlantModel:
    """A plant of the library or of a file, with its python-control form."""

    plant: Plant

    def __getattr__(self, name):
        return getattr(self.plant, name)

    def to_control(self):
        """The plant's discrete model as a ``control.TransferFunction`` (V in, output unit out, dt = Ts s),
        input delay included (z^-N); input ``u``, output ``y``."""
        import control as ct  # python-control only when asked for (importing it costs about a second)
        return ct.tf(np.asarray(self.plant.num, float), np.asarray(self.plant.den, float), self.plant.Ts,
                     inputs="u", outputs="y")


class Controller:
    """A certified controller, from a certificate's ``controller`` entry.

    Parameters
    ----------
    entry : dict
        The certificate's ``controller`` (its realisation ``state_space``: inputs (r, y_m), output
        the commanded voltage, anti-windup vector; ``num``/``den``: the feedback path C(z),
        u = -C(z) y_m).
    actuator : tuple of float
        Voltage limits (V).
    """

    def __init__(self, entry: dict, actuator: tuple[float, float]):
        self.entry = entry
        self.family = entry["type"]
        self.Ts = float(entry["Ts"])
        self.u_min, self.u_max = (float(v) for v in actuator)
        s = entry["state_space"]
        n = len(s["anti_windup"])
        ss = DiscreteSS(np.asarray(s["A"], float).reshape(n, n), np.asarray(s["B"], float),
                        np.asarray(s["C"], float), s["D"] if np.ndim(s["D"]) == 0 else np.asarray(s["D"], float))
        B2, D2 = two_input(ss)  # an error-driven realisation (one input e = r - y) as the (r, y) pair
        self.A = ss.A
        self.B = np.asarray(B2, float).reshape(n, 2)
        self.C = np.asarray(s["C"], float).reshape(1, n)
        self.D = np.asarray(D2, float).reshape(1, 2)
        self.anti_windup = np.asarray(s["anti_windup"], float).reshape(n)

    @property
    def parameters(self) -> dict:
        """The family's scalar parameters as certified (PID gains, LQR weights, MPC horizon and weights...)."""
        return {k: v for k, v in self.entry.items() if isinstance(v, (int, float, str, bool)) or v is None}

    def to_control(self):
        """The linear law as a ``control.StateSpace``: u = K [r; y] before the saturation, dt = Ts s.

        Inputs ``['r', 'y']`` (reference and measurement, the plant's output unit), output ``['u']``
        (V); setpoint weights and the sign of the feedback are in the matrices. For an MPC this is
        its unconstrained law (the QP's solution whenever no bound is active); the saturation and
        the anti-windup (``anti_windup``) act only at a limit and are not part of it.
        """
        import control as ct  # python-control only when asked for (importing it costs about a second)
        return ct.ss(self.A, self.B, self.C, self.D, self.Ts, inputs=["r", "y"], outputs=["u"])

    def feedback_path(self):
        """C(z) of the feedback path as a ``control.TransferFunction`` (dt = Ts s): u = -C(z) y for r = 0."""
        import control as ct  # python-control only when asked for
        return ct.tf(np.asarray(self.entry["num"], float), np.asarray(self.entry["den"], float), self.Ts,
                     inputs="y", outputs="u")

    def __repr__(self) -> str:
        return f"Controller({self.family}, {self.A.shape[0]} states, Ts {self.Ts:g} s)"


def _controller_of(cert: dict) -> Controller | None:
    if cert.get("controller") is None:
        return None
    a = cert["actuator"]
    return Controller(cert["controller"], (a["min_V"], a["max_V"]))


@dataclass
class CompileResult:
    """What :func:`compile` gives back.

    Attributes
    ----------
    verdict : str
        ``pass``, ``fail`` or ``infeasible_as_expected``.
    certificate : Certificate
        The typed certificate (the dict form is ``certificate_dict``).
    controller : Controller or None
    messages : list of str
        Every failed requirement with its value and why, or what was proven.
    lock : LockDecision or None
        What was done with the committed lock (None when no ``controllers_dir`` was given).
    out_dir : Path or None
        ``out_dir/<stem>/`` when outputs were written.
    """

    verdict: str
    certificate: Certificate
    certificate_dict: dict
    controller: Controller | None
    messages: list
    lock: LockDecision | None = None
    out_dir: Path | None = None

    @property
    def passed(self) -> bool:
        """The spec is met (or proven infeasible as it declares)."""
        return self.verdict in ("pass", "infeasible_as_expected")


@dataclass
class VerifyResult:
    """What :func:`verify_certificate` gives back: the checks of ``synth verify``."""

    ok: bool
    messages: list
    verdict: str | None
    certificate: Certificate | None
    controller: Controller | None
    check: LockCheck | None = field(default=None, repr=False)


def load_spec(path: str | Path) -> SpecFile:
    """Read a spec file and resolve it against its plants (no design yet).

    Raises
    ------
    synth.errors.InputError
        A malformed spec or plant, with file, line and column.
    """
    return SpecFile(Path(path), load_problem(path))


def load_plant(name_or_path: str | Path) -> PlantModel:
    """A plant by name (the current directory's project, ``$SYNTH_PLANTS``, the library) or by file path."""
    return PlantModel(_load_plant(name_or_path, plant_folders(find_root())))


def compile(spec: SpecFile | str | Path, out_dir: str | Path | None = None,  # noqa: A001 (the issue's name)
            controllers_dir: str | Path | None = None, relock: bool = False, physical_limit: bool = True,
            report: bool = False, log=lambda s: None, resolve: bool = False) -> CompileResult:
    """Design, verify and certify a spec; writes nothing unless asked.

    Parameters
    ----------
    spec : SpecFile or path
    out_dir : path, optional
        Write ``out_dir/<stem>/`` (certificate, one CSV per scenario; plots and pages with
        ``report``) as ``synth compile`` does.
    controllers_dir : path, optional
        Read the committed lock there and keep or rewrite it by the rules of ``synth compile``
        (see :mod:`synth.lock`); only with ``out_dir``.
    relock : bool
        Rewrite the lock even when the committed one still holds.
    resolve : bool
        Design afresh even when the committed lock is up to date (spec and plants unchanged, the
        design re-verified), and compare; by default such a lock is re-verified and kept unsolved.
    physical_limit : bool
        Bound every step's settling by the physical-limit LP.
    """
    from .pipeline import solve_problem
    from .report.outputs import write_compiled
    from .diagnosis import load_limit_cache
    sf = spec if isinstance(spec, SpecFile) else load_spec(spec)
    lock = None
    if controllers_dir is not None:
        if out_dir is None:
            raise InputError("compile: a controllers_dir needs an out_dir (the lock is written with the outputs)")
        lock = read_lock(Path(controllers_dir) / f"{sf.path.stem}.json")
    outcome = solve_problem(sf.problem, log, physical_limit, None, load_limit_cache(controllers_dir), report and
                            out_dir is not None, lock, relock, resolve)
    where = None
    if out_dir is not None:
        res = write_compiled(sf.path, sf.problem, outcome, out_dir, controllers_dir, report)
        where = res.out_dir
    cert = outcome.certificate
    return CompileResult(cert["verdict"], validate_certificate(cert, str(sf.path)), cert, _controller_of(cert),
                         list(outcome.messages), outcome.lock, where)


def verify_spec(spec: str | Path, controllers_dir: str | Path | None = None, members: str = "simulated"
                ) -> VerifyResult:
    """The checks of ``synth verify`` for one spec: its committed lock (``controllers_dir/<stem>.json``, by default
    the ``controllers/`` folder of the spec's project root) re-verified without re-solving.

    ``members`` ``"recorded"`` checks the uncertainty sets' recorded member summaries instead of
    verifying every member again (``synth verify --recorded-members``; see
    :func:`synth.lock.check_certificate`)."""
    spec = Path(spec)
    if controllers_dir is None:
        root = find_root(spec.parent)
        controllers_dir = (root if root is not None else spec.parent) / "controllers"
    lock = Path(controllers_dir) / f"{spec.stem}.json"
    if not lock.is_file():
        return VerifyResult(False, [f"no certificate {lock}: run 'synth compile {spec}' and commit it"], None, None,
                            None)
    return _verify(load_problem(spec), read_certificate(lock), lock, members)


def verify_certificate(path: str | Path, spec: str | Path | None = None, members: str = "simulated") -> VerifyResult:
    """The checks of ``synth verify`` on a lock file: hashes, the controller re-verified, the proofs, the verdict.

    Parameters
    ----------
    path : path
        A certificate (``controllers/<spec>.json``).
    spec : path, optional
        Its spec; by default the one the certificate names, relative to the certificate's
        project root (the directory above ``controllers/`` holding ``pyproject.toml``).
    members : {"simulated", "recorded"}
        Verify the uncertainty sets' members again, or check their recorded summaries (see
        :func:`synth.lock.check_certificate`).
    """
    path = Path(path)
    cert = read_certificate(path)
    if spec is None:
        root = find_root(path.parent) or Path.cwd()
        spec = root / cert["spec"]
    if not Path(spec).is_file():
        raise InputError(f"{path}: its spec {spec} does not exist (give spec=...)")
    return _verify(load_problem(spec), cert, path, members)


def _verify(problem: DesignProblem, cert: dict, lock: Path, members: str = "simulated") -> VerifyResult:
    res = check_certificate(problem, cert, members=members, timed=False)  # no step times are read here
    msgs = [m.replace(f"{cert.get('spec', 'the certificate')} was locked", f"{lock} was written") for m in res.messages]
    res.messages = msgs
    return VerifyResult(res.ok, msgs, cert.get("verdict"), validate_certificate(cert, str(lock)), _controller_of(cert),
                        res)
