# expect: peak_error_max judges the response to load events, and the scenario has none
plant: ipmc1-position
controller: {family: pid}
actuator: {min: -3 V, max: 3 V}
requirements: {overshoot_max: 20 %}
scenarios:
  - name: s
    duration: 10 s
    reference: [{at: 1 s, value: 0.1 mm}]
    requirements: {peak_error_max: 10 um}
