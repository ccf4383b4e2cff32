# expect: missing required key 'actuator'
plant: ipmc1-position
controller: {family: pid}
requirements: {overshoot_max: 20 %}
scenarios:
  - {name: s, duration: 10 s, reference: [{at: 1 s, value: 0.1 mm}]}
