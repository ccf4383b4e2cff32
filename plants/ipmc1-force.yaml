# IPMC finger 1, blocked tip force (load cell, range below about 6 mN), fourth-order Box-Jenkins model.
name: ipmc1-force
description: IPMC finger 1, voltage to blocked tip force
quantity: force
input_unit: V
output_unit: N
sample_time: 0.004
identified_band_hz: [0.01, 5.0]   # 1 V chirp, 0.01-5 Hz (Section 4.3.2)
published:
  tf:
    num: [1.659e-5, -3.906e-5, 2.89e-5, -6.432e-6]
    den: [1, -3.726, 5.212, -3.245, 0.759]
    source: "eq. (4-24), G_1f(z), line 779"
  zpk:
    zeros: ["0.9912", "0.9522", "0.4108"]
    poles: ["0.9954", "0.9718", "0.8795+0.1053j", "0.8795-0.1053j"]
    gain: 1.659e-5
    source: "Table 4-3, line 792 (gain: leading numerator coefficient of (4-24))"
use: zpk
use_reason: >-
  The poles cluster near z = 1, so the 4-digit coefficients of (4-24) move them: the printed
  denominator has a pole at z = 1.0000 (a near-integrator, DC gain of order 1e6 N/V). Table 4-3's
  poles and zeros are stable and give a DC gain near 1e-3 N/V, consistent with the load-cell
  data, so the tool uses Table 4-3 with the gain of the printed leading numerator coefficient.
provenance: "Yun (2006), Section 4.3.2, eq. (4-24) and Table 4-3; force PID (6-1)/(6-2), margins in Fig. 6-7"
notes:
  - "Coefficient rounding in (4-24): the printed tf and Table 4-3 disagree; see the consistency checks."
  - "Fig. 6-7 quotes 58.3 deg at 5.4 Hz for the loop with C_1f of (6-2)."
