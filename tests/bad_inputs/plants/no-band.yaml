name: no-band
description: a first-order lag without a stated identified band
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.01
published:
  tf: {num: [0.1], den: [1, -0.9], source: "made up for this test"}
use: tf
use_reason: the only form
provenance: test input
