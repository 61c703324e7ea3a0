# P = I, but the abstraction is far noisier than the system: R̂_r = 1 ≠ R = 0.01.
P: [[1.0]]
R_r: [[1.0]]
