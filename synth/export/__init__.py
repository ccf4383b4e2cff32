"""Export of a committed, verified controller to code for the rig.

Only what a lock certifies is exported: :mod:`synth.export.c` reads ``controllers/<spec>.json``,
re-checks it (:func:`synth.lock.check_locked`) and writes plain C99 that computes the verified
sample of the closed loop (README "One sample of the closed loop"), with a replay harness that
compares the C law with the re-simulated scenarios. An MPC (:mod:`synth.export.mpc_c`) is OSQP's
embedded code of the verified QP law (:mod:`synth.export.osqp_code`) and synth's wrapper around it.
"""
from __future__ import annotations

from .c import (REPLAY_TOL_V, CExport, LinearLaw, MPCLaw, bumpless_matrices, c_stem, export_c, float_check, linear_law,
                prepare, render_c, replay, replay_exported, write_scenario_csvs)

__all__ = ["REPLAY_TOL_V", "CExport", "LinearLaw", "MPCLaw", "bumpless_matrices", "c_stem", "export_c", "float_check",
           "linear_law", "prepare", "render_c", "replay", "replay_exported", "write_scenario_csvs"]
