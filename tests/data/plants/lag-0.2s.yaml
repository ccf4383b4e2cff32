# first-order lag 2/(0.2 s + 1) mm/V at 10 ms: the small plant of the measurement-filter tests
name: lag-0.2s
description: first-order lag 2/(0.2 s + 1) mm/V, discretised (zoh)
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.01
discretization: zoh
identified_band_hz: [0.01, 20]
published:
  ct_tf: {num: [2], den: [0.2, 1], source: test}
use: ct_tf
use_reason: a test model written for the test suite
provenance: written for the tests of the PID's measurement filter
