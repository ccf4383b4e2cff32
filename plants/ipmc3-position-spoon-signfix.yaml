# IPMC finger 3 with a spoon tip: eq. (6-4) with ONE SIGN CHANGED, a hypothesis, not published data.
# The model as printed is ipmc3-position-spoon; designs for finger 3 use this variant.
name: ipmc3-position-spoon-signfix
description: IPMC finger 3 with spoon tip, voltage to tip position (constant numerator term -437.8, sign-flip hypothesis)
quantity: position
input_unit: V
output_unit: mm   # ASSUMED: (6-4) states no unit; see the notes of ipmc1-position-spoon
output_unit_assumed: true
sample_time: 0.004
identified_band_hz: [0.01, 1.0]   # chirp 0.01-1 Hz, 1 V, as for the printed model
published:
  tf:
    num: [451.1, -1340, 1327, -437.8]
    den: [1, -1.045, -0.2556, 0.8711, -0.5366]
    source: >-
      eq. (6-4), G_3p(z), with the sign of the constant numerator term flipped (printed +437.8,
      here -437.8); every other coefficient as printed
use: tf
use_reason: >-
  A documented variant of the printed model: the one-sign correction that makes G_3p(z) agree
  with fingers 1 and 2 and with the published controller C_3p of (6-5). The printed model stays
  in the library as ipmc3-position-spoon.
provenance: >-
  K. S. Yun, dissertation, Texas A&M, 2006, Section 6.3, eq. (6-4) (finger 3, constant
  numerator term's sign flipped by hypothesis) and the integral controller C_3p of eq. (6-5)
notes:
  - >-
    For the flip (1), zeros: with -437.8 the zeros are 1.033 +/- 0.077j and 0.905, a complex
    pair just outside the unit circle next to a real zero just inside, near z = 1 - the pattern
    of finger 1 (1.093 +/- 0.098j, 0.943), finger 2 (1.067, 0.958 +/- 0.070j) and all three
    models of eq. (4-22) (Table 4-1). As printed they are 1.614 +/- 1.081j (|z| = 1.94) and
    -0.257, unlike any other position model. The numerator sums to 0.30 (fingers 1 and 2:
    0.40, 0.04); as printed to 875.9.
  - >-
    For the flip (2), the controller: the three controllers of (6-5) share one zero
    (z = -1.840) with gains in the ratio 1 : 1.95 : 1.70, one design scaled per finger. As
    printed, finger 3's DC gain (2.6e4 per V) is about 1e4 times fingers 1 and 2 (2.90, 4.12),
    and C_3p makes the printed loop unstable (max |pole| 1.551, PM 11.2 deg at 71 Hz, Ms 8.0),
    although the demonstration ran with it. With the flip the loop is stable (max |pole|
    0.9863), DC gain 8.85, and one crossover (56.8 Hz) has PM 60.07 deg - the very value C_1p
    gives on finger 1 at its 44.7 Hz crossover, as "scale the gain to a 60 deg phase margin"
    would leave. That PM moves about 0.9 deg per 1 % of controller gain, so the printed gain
    sits within 0.1 % of the gain giving 60 deg there; as printed no crossover comes near
    60 deg for any gain within +/-10 %.
  - >-
    Against the flip (1): it changes published data on a pattern, and the text gives no
    correction; another misprint (in this or another coefficient) could restore consistency
    as well, and no measured data remains to tell them apart. Finger 3's denominator is unlike
    fingers 1 and 2 too (a real pole at z = -0.925, an oscillation near Nyquist), and its fit is
    the lowest (74.11 % against 88.49 and 87.39 %), so finger 3's model may simply differ.
  - >-
    Against the flip (2): with the flip the smallest |PM| of C_3p is 53.6 deg, at the 0.79 Hz
    crossover inside the identified band, not 60 deg (the 60.07 deg is met only at 56.8 Hz, far
    outside it, as for finger 1 at 44.7 Hz). And the flipped DC gain (8.85, 30 times the 0.225 mm/V of eq. (4-22)) is not
    fixed by the printed digits: the numerator's sum, 0.30, is smaller than the 1.1 its
    rounding allows, and within half a unit of the printed digits the DC gain ranges over
    about -11 to 29 (5-95 %).
  - "In-band gain |G| = 8.85, 8.10, 6.60 per V at 0.01, 0.5, 1 Hz; oscillatory poles at 34.5 Hz and at Nyquist lie outside the identified band."
  - "Output unit: ASSUMED mm, as for the printed model (notes of ipmc1-position-spoon)."
