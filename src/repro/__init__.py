"""repro: automata-based controller synthesis for stochastic games, reproduced."""

__version__ = "0.1.0"
