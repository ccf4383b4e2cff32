"""synth: declarative, optimization-based controller synthesis with exact closed-loop verification.

The pipeline, one module per stage: :mod:`synth.spec` (YAML spec) -> :mod:`synth.plant`
(identified models) -> :mod:`synth.problem` -> :mod:`synth.backends` (NLP/QP) ->
:mod:`synth.families` (controllers) -> :mod:`synth.verify` (exact closed-loop checks) ->
:mod:`synth.report` (certificates). :mod:`synth.pipeline` is where they meet.
"""

__version__ = "0.1.0"
