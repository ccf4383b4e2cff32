"""synth: declarative, optimization-based controller synthesis with exact closed-loop verification.

The pipeline, one module per concern, imports running one way: :mod:`synth.spec` (YAML spec)
-> :mod:`synth.plant` (identified models) -> :mod:`synth.problem` -> :mod:`synth.search`
(batch evaluator, engine) -> :mod:`synth.families` (controllers) -> :mod:`synth.verify`
(exact closed-loop checks) -> :mod:`synth.certificate` -> :mod:`synth.diagnosis` ->
:mod:`synth.report`; :mod:`synth.pipeline` orchestrates, :mod:`synth.api` is the Python API
(``synth.load_spec``, ``synth.compile``, ``synth.verify_certificate``, ``synth.load_plant``) and
:mod:`synth.cli` the command line over it.
"""

import os

# The batch kernel runs its loops on OpenMP threads (numba). GNU OpenMP's default is to spin while a thread
# waits for the others; on a machine with a busy core that made a compile 4-5 times slower (measured: 12.1 s
# against 2.5 s). Waiting passively costs nothing measurable on an idle machine. Set before numba starts OpenMP.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from .version import __version__  # noqa: E402  (after the OpenMP setting above)

# The Python API (synth.api), loaded on first use: `import synth` stays cheap for the command line.
_API = ("load_spec", "load_plant", "compile", "verify_certificate", "verify_spec", "SpecFile", "PlantModel",
        "Controller", "CompileResult", "VerifyResult")
__all__ = ["__version__", *_API]


def __getattr__(name):
    if name in _API:
        from . import api  # the API's modules (numpy, the spec loader) on first use, not at import
        return getattr(api, name)
    raise AttributeError(f"module 'synth' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
