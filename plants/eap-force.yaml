# EAP strip, blocked tip force (load cell), fourth-order Box-Jenkins model.
name: eap-force
description: EAP strip, voltage to blocked tip force
quantity: force
input_unit: V
output_unit: N
sample_time: 0.004
identified_band_hz: [0.01, 1.0]   # not stated for force; Section 4.3 says the method is that of the position case
published:
  tf:
    num: [9.4e-4, -2.902e-3, 3.013e-3, -1.05e-3]
    den: [1, -1.51, 0.09429, 0.6785, -0.2599]
    source: "eq. (4-23), line 717"
  zpk:
    zeros: ["1.0614+0.1777j", "1.0614-0.1777j", "0.9642"]
    poles: ["-0.6761", "0.9915", "0.5973+0.1760j", "0.5973-0.1760j"]
    gain: 9.4e-4
    source: "Table 4-2, line 721 (gain not tabulated: leading numerator coefficient of (4-23))"
use: tf
use_reason: >-
  The tf poles agree with Table 4-2 to the printed digits; the equation is used as printed.
provenance: "Yun (2006), Section 4.3.1, eq. (4-23) and Table 4-2; force PID (6-3)"
notes:
  - "The identified band for the force model is not stated; the position case's 0.01-1 Hz is assumed."
