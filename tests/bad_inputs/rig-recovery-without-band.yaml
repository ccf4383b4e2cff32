# expect: recovery_time_max needs recovery_band
plant: ipmc1-position
controller: {family: pid}
actuator: {min: -3 V, max: 3 V}
requirements: {overshoot_max: 20 %, recovery_time_max: 2 s}
scenarios:
  - {name: s, duration: 10 s, reference: [{at: 1 s, value: 0.1 mm}], load: [{at: 6 s, value: 0.1 V}]}
