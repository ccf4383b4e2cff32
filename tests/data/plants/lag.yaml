# first-order lag 1/(1 + s) sampled (zoh) at 50 ms: the smallest model for tests that compile
name: lag
description: first-order lag 1/(1 + s) sampled (zoh) at 50 ms, exp(-0.05) = 0.951229424500714
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.05
identified_band_hz: [0.01, 10]
published:
  tf: {num: [0.048770575499286], den: [1, -0.951229424500714], source: test}
use: tf
use_reason: a test model written for the test suite
provenance: written for the tests of load disturbances, sensor noise and computation delay
