# IPMC finger 2, tip position (laser distance sensor), fourth-order Box-Jenkins model.
name: ipmc2-position
description: IPMC finger 2 of the three-finger gripper, voltage to tip position
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.004
identified_band_hz: [0.01, 5.0]
published:
  tf:
    num: [0.2338, -0.6801, 0.6718, -0.2249]
    den: [1, -0.3604, -1.22, -0.07111, 0.6537]
    source: "eq. (4-22), G_2p(z), line 670"
  zpk:
    zeros: ["0.9784+0.2304j", "0.9784-0.2304j", "0.9521"]
    poles: ["-0.7577+0.4146j", "-0.7577-0.4146j", "0.9943", "0.8814"]
    gain: 0.2338
    source: "Table 4-1, line 676 (gain not tabulated: leading numerator coefficient of (4-22))"
use: tf
use_reason: >-
  The transfer-function coefficients agree with Table 4-1 to the printed digits, so the
  published equation is used as printed.
provenance: "Yun (2006), Section 4.2.2, eq. (4-22) and Table 4-1; open-loop phase margin 180 deg quoted at line 684"
notes:
  - "Poles at -0.7577+/-0.4146j (about 106 Hz) lie far outside the identified band."
