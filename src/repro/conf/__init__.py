"""Hydra config groups of repro (YAML files shipped with the package)."""
