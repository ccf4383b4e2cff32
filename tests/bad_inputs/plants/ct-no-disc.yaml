name: ct-no-disc
description: test plant
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.004
published:
  ct_tf: {num: [1], den: [1, 1], source: test}
use: ct_tf
use_reason: test
identified_band_hz: [0.01, 5.0]
provenance: test
