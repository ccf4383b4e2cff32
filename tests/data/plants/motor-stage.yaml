name: motor-stage
description: DC-motor position stage 1/(s (0.05 s + 1)) rad/V
quantity: position              # position | force
input_unit: V
output_unit: rad
sample_time: 0.001
open_loop: integrating          # stable (default) | integrating (poles at z = 1) | unstable
# input_delay: 0.12 s           # or `12 samples`; {value: 0.123 s, round: true} rounds to whole samples
# identified_band_hz: [0.05, 5] # optional: without it crossovers carry no band flag
discretization: zoh
published:
  ct_tf: {num: [1], den: [0.05, 1, 0], source: "step test, 2026-11"}
use: ct_tf
use_reason: the only form there is
provenance: "step test of the stage at 2 V, 2026-11"
