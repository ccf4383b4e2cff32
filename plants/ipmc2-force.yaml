# IPMC finger 2, blocked tip force (load cell), third-order Box-Jenkins model.
name: ipmc2-force
description: IPMC finger 2, voltage to blocked tip force
quantity: force
input_unit: V
output_unit: N
sample_time: 0.004
identified_band_hz: [0.01, 5.0]
published:
  tf:
    num: [6.245e-5, -1.006e-4, 3.863e-5]
    den: [1, -2.55, 2.137, -0.5873]
    source: "eq. (4-24), G_2f(z), line 781"
  zpk:
    zeros: ["0.9782", "0.6323"]
    poles: ["0.9892", "0.9031", "0.6574"]
    gain: 6.245e-5
    source: "Table 4-3, line 792 (gain: leading numerator coefficient of (4-24))"
use: zpk
use_reason: >-
  The printed denominator of (4-24) has a pole at z = 1.0074, outside the unit circle, so the
  printed tf is unstable; Table 4-3 lists stable poles 0.9892/0.9031/0.6574. The tool uses
  Table 4-3 with the gain of the printed leading numerator coefficient.
provenance: "Yun (2006), Section 4.3.2, eq. (4-24) and Table 4-3; force PID (6-1)/(6-2), margins in Fig. 6-7"
notes:
  - "Coefficient rounding in (4-24) makes the printed tf unstable; see the consistency checks."
  - "Fig. 6-7 quotes 59.8 deg at 9.29 Hz for the loop with C_2f of (6-2)."
