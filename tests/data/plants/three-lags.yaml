# 1/(s + 1)^3, the plant of MATLAB pidtune's documentation example, discretised (zoh) at 0.05 s
name: three-lags
description: three equal lags 1/(s + 1)^3 (pidtune's documentation example), discretised (zoh)
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.05
discretization: zoh
published:
  ct_tf: {num: [1], den: [1, 3, 3, 1], source: "pidtune documentation example"}
use: ct_tf
use_reason: a test model written for the test suite
provenance: written for the tests (the plant of pidtune's documentation example)
