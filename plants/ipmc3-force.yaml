# IPMC finger 3, blocked tip force (load cell), third-order Box-Jenkins model.
name: ipmc3-force
description: IPMC finger 3, voltage to blocked tip force
quantity: force
input_unit: V
output_unit: N
sample_time: 0.004
identified_band_hz: [0.01, 5.0]
published:
  tf:
    num: [9.17e-6, -4.118e-6, -4.802e-6]
    den: [1, -2.594, 2.225, -0.6308]
    source: "eq. (4-24), G_3f(z), line 783"
  zpk:
    zeros: ["0.9822", "-0.5331"]
    poles: ["0.9919", "0.8780", "0.7243"]
    gain: 9.17e-6
    source: "Table 4-3, line 792 (gain: leading numerator coefficient of (4-24))"
use: zpk
use_reason: >-
  Like fingers 1 and 2, the pole cluster near z = 1 makes the rounded coefficients of (4-24)
  unreliable; Table 4-3 is used with the gain of the printed leading numerator coefficient, so
  all three force fingers are built the same way.
provenance: "Yun (2006), Section 4.3.2, eq. (4-24) and Table 4-3; force PID (6-1)/(6-2), margins in Fig. 6-7"
notes:
  - "Fig. 6-7 quotes 60.3 deg at 6.16 Hz for the loop with C_3f of (6-2)."
