# Stay within |y| <= 0.5 for 30 steps (F holds the bad prefixes: worst-case violation).
name: stay_in_lane
problem: violation
horizon: 30
states: [ok, out]
initial: ok
accepting: [out]
labels:
  lane: "[-0.5, 0.5]"
  outside: else
sink_letter: outside
transitions:
  ok: {lane: ok, outside: out}
  out: out
