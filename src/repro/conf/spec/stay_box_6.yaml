# CS1BAS: both zone temperatures stay in [19.5, 20.5] for 6 steps. F = {out} holds the bad prefixes.
defaults:
  - base_spec
  - _self_

name: stay_box_6
description: y = (x1, x2) stays in [19.5, 20.5]² for 6 steps
problem: violation
horizon: 6
states: [ok, out]
initial: ok
accepting: [out]
labels:
  safe: "[19.5, 20.5] x [19.5, 20.5]"
  unsafe: else
sink_letter: unsafe
transitions:
  ok: {safe: ok, unsafe: out}
  out: out
