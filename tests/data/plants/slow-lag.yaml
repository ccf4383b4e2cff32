# A slow first-order lag 1/(10 s + 1), discretised (zoh) at 10 ms: its fastest PI needs a proportional gain
# far above 100 / K0, where the default box of a PID ends
name: slow-lag
description: a slow first-order lag 1/(10 s + 1), discretised (zoh)
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.01
discretization: zoh
published:
  ct_tf: {num: [1], den: [10, 1], source: "written for the test suite"}
use: ct_tf
use_reason: a test model written for the test suite
provenance: written for the tests (a lag much slower than the loop it needs)
