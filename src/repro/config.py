"""Composing experiment configs (Hydra) into plain, validated mappings.

``compose_experiment("quadrotor_psi3", ["abstraction.eta=[0.04,0.05]"])`` is what
``python -m repro experiment=quadrotor_psi3 abstraction.eta=[0.04,0.05]`` runs on,
inside or outside a Hydra application.  Nothing here instantiates a ``_target_``:
configs are data.
"""

from __future__ import annotations

from typing import Any

def compose_experiment(name: str, overrides: list[str] | tuple[str, ...] = ()) -> dict[str, Any]:
    """The composed config of ``experiment=<name>`` as a plain dict (inside or outside Hydra)."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    args = [f"experiment={name}", *overrides]
    if GlobalHydra.instance().is_initialized():
        cfg = compose("config", overrides=args)
    else:
        with initialize_config_module("repro.conf", version_base="1.3"):
            cfg = compose("config", overrides=args)
    from .schemas import validate
    validate(cfg)
    return OmegaConf.to_container(cfg, resolve=True)


def plain_config(cfg: Any) -> Any:
    """A DictConfig (or anything mapping-like) as plain Python containers."""
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf
        if isinstance(cfg, (DictConfig, ListConfig)):
            return OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover
        pass
    return cfg
