"""Data shipped with repro (the paper claims)."""
