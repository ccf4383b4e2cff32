# IPMC finger 3, tip position (laser distance sensor), third-order Box-Jenkins model.
name: ipmc3-position
description: IPMC finger 3 of the three-finger gripper, voltage to tip position
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.004
identified_band_hz: [0.01, 5.0]
published:
  tf:
    num: [-0.0755, 0.1973, -0.1168]
    den: [1, -0.495, -0.2224, -0.2604]
    source: "eq. (4-22), G_3p(z), line 671"
  zpk:
    zeros: ["1.7069", "0.90632"]
    poles: ["0.98736", "-0.24618+0.4507j", "-0.24618-0.4507j"]
    gain: -0.0755
    source: "Table 4-1, line 676 (gain not tabulated: leading numerator coefficient of (4-22))"
use: tf
use_reason: >-
  The transfer-function coefficients agree with Table 4-1 to the printed digits, so the
  published equation is used as printed.
provenance: "Yun (2006), Section 4.2.2, eq. (4-22) and Table 4-1; open-loop phase margin quoted as infinite at line 684"
notes:
  - "Third order (better cross-validation than fourth order, line 682)."
  - "Non-minimum-phase zero at z = 1.7069: the step response starts in the wrong direction."
