# A PI with no anti-windup (anti_windup: 0, a valid choice where the actuator never saturates) on pidtune's
# example plant: the engine must score what verification checks, so a factor of 1 by choice is no penalty.
plant: plants/three-lags.yaml
controller: {family: pid, derivative: false, anti_windup: 0, engine: {population: 16, generations: 20, local_evaluations: 150}}
actuator: {min: -100 V, max: 100 V}
requirements:
  settling_time_max: 20 s
  settling_band: 2 %
  zero_steady_state_error: true
  phase_margin_min: 60 deg
scenarios:
  - {name: unit-step, duration: 30 s, reference: [{at: 1 s, value: 1 mm}]}
objective: fastest_settling
