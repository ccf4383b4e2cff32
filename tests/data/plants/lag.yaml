# first-order lag 1/(1 + s), discretised (zoh): the smallest model for tests that compile
name: lag
description: first-order lag 1/(1 + s), discretised (zoh)
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.05
discretization: zoh
published:
  ct_tf: {num: [1], den: [1, 1], source: test}
use: ct_tf
use_reason: a test model written for the test suite
provenance: written for the tests of load disturbances, sensor noise and computation delay
