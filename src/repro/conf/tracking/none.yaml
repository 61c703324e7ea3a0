# No tracking.
defaults:
  - base_tracking
  - _self_

enabled: false
