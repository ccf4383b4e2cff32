# expect: not a whole number: give a multiple of the sample time
plant: ipmc1-position
controller: {family: pid}
actuator: {min: -3 V, max: 3 V}
computation_delay: 0.015 s
requirements: {overshoot_max: 20 %}
scenarios:
  - {name: s, duration: 10 s, reference: [{at: 1 s, value: 0.1 mm}]}
