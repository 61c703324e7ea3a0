# No tracking.
enabled: false
experiment: repro
uri: null
