name: unknown-unit
description: test plant whose output unit is not stated (as in a model published without one)
quantity: position
input_unit: V
output_unit: unknown
sample_time: 0.004
published:
  tf: {num: [0.01], den: [1, -0.9], source: test}
use: tf
use_reason: test
provenance: test
