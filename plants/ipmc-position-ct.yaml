# Continuous IPMC position model used by the dissertation's LQR script (Appendix B).
name: ipmc-position-ct
description: IPMC finger position model of the LQR-with-observer design, continuous time
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.004
identified_band_hz: [0.01, 5.0]
published:
  ct_tf:
    num: [0, 97.931, 93870, 8.6441e+006, 1.6758e+008]
    den: [1, 887.96, 3.5973e+005, 2.4088e+008, 4.677e+008]
    source: "Appendix B, 'LQR with Observer' script, n1/d1, line 1386"
discretization: zoh
use: ct_tf
use_reason: "The script discretises n1/d1 with c2d (zero-order hold) at Ts = 0.004 s; the tool does the same."
provenance: "Yun (2006), Section 5.4 and Appendix B; LQR gain K = [0.031286 : ...] with Q = 0.001 I, R = 1"
notes:
  - "Named 'Gtf5_0c 1 Hz' in the script; which finger it belongs to is not stated."
