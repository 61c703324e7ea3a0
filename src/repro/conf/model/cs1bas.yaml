# ARCH-COMP 2019 stochastic benchmark CS1BAS: a 4-D building-automation model (two zones x1, x2 and their
# walls x3, x4), one heating input. Source: A. Abate et al., "ARCH-COMP19 Category Report: Stochastic
# Modelling", EPiC Series in Computing 61 (2019), Section 4.2.1, eq. (5). Its Σ multiplies standard normal
# noise, so it is R here (other tools' copies differ: one reads 0.0774 as a variance and uses c1 = 3.4378).
defaults:
  - base_model
  - _self_

name: cs1bas
A: [[0.6682, 0.0, 0.02632, 0.0],
    [0.0, 0.6830, 0.0, 0.02096],
    [1.0005, 0.0, -0.000499, 0.0],
    [0.0, 0.8004, 0.0, 0.1996]]
B: [[0.1320], [0.1402], [0.0], [0.0]]
c: [3.3378, 2.9272, 13.0207, 10.4166]
C: [[1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0]]
D: [[0.0], [0.0], [0.0], [0.0]]
E: null
F: null
R: [[0.0774, 0.0, 0.0, 0.0],
    [0.0, 0.0774, 0.0, 0.0],
    [0.0, 0.0, 0.3872, 0.0],
    [0.0, 0.0, 0.0, 0.3098]]
nonlinearity: zero
U: {lo: [15.0], hi: [22.0]}
W: {lo: [0.0], hi: [0.0]}
