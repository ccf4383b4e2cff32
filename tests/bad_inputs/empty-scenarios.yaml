# expect: at least 1 item
plant: ipmc1-position
controller: {family: pid}
actuator: {min: -3 V, max: 3 V}
requirements: {overshoot_max: 20 %}
scenarios: []
