# expect: must be above 1
plant: ipmc1-position
controller: {family: pid}
actuator: {min: -3 V, max: 3 V}
requirements: {overshoot_max: 20 %}
scenarios:
  - {name: s, duration: 10 s, reference: [{at: 1 s, value: 0.1 mm}]}
amplitude_checks: {multiples: [0.5, 2]}
