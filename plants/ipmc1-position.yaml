# IPMC finger 1, tip position (laser distance sensor), fourth-order Box-Jenkins model.
name: ipmc1-position
description: IPMC finger 1 of the three-finger gripper, voltage to tip position
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.004            # s, dSPACE loop at 250 Hz
identified_band_hz: [0.01, 5.0]   # chirp 0.01-5 Hz, 1-3 V, 40 s (Section 4.2.2)
published:
  tf:
    num: [0.4995, -1.496, 1.515, -0.5171]
    den: [1, -1.579, 1.344, -1.252, 0.4918]
    source: "eq. (4-22), G_1p(z), line 669"
  zpk:
    zeros: ["1.0277+0.2136j", "1.0277-0.2136j", "0.9396"]
    poles: ["-0.0210+0.8877j", "-0.0210-0.8877j", "0.9929", "0.6281"]
    gain: 0.4995
    source: "Table 4-1, line 676 (gain not tabulated: leading numerator coefficient of (4-22))"
use: tf
use_reason: >-
  The transfer-function coefficients agree with Table 4-1 to the printed digits, so the
  published equation is used as printed.
provenance: "Yun (2006), Section 4.2.2, eq. (4-22) and Table 4-1; open-loop phase margin 40.1 deg quoted at line 684"
notes:
  - "Lightly damped poles at about 63 Hz lie far outside the identified band; |G| crosses 1 near 49 Hz and 90 Hz."
