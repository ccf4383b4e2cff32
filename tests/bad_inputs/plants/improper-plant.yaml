name: improper-plant
description: test plant
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.004
published:
  tf: {num: [1, 0.1, 0.2], den: [1, -0.5], source: test}
use: tf
use_reason: test
identified_band_hz: [0.01, 5.0]
provenance: test
