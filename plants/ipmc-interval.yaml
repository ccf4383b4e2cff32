# Interval (coefficient-box) model of the IPMC position family, continuous time.
name: ipmc-interval
description: IPMC position models with numerator and denominator coefficients in published intervals
quantity: position
input_unit: V
output_unit: mm
sample_time: 0.004
identified_band_hz: [0.01, 5.0]
published:
  ct_interval_tf:
    num: [[1.207, 7.208], [1906, 2299], [2.04e+5, 9.816e+5], [4.32e+5, 1.355e+7]]
    den: [[1, 1], [22.66, 500.3], [2.068e+5, 6.805e+5], [1.932e+6, 1.602e+7], [5.109e+5, 3.266e+7]]
    source: "eq. (4-18), line 590"
discretization: zoh
use: ct_interval_tf
use_reason: >-
  The nominal member is the centre of every coefficient box, discretised by zero-order hold;
  members for robustness studies are drawn from the boxes.
provenance: "Yun (2006), Section 4.2.2, eq. (4-18)"
notes:
  - "The boxes are wide: with coefficients drawn independently the DC gain spans three orders of magnitude and some members are unstable; the interval checks report the measured range and fraction."
