"""Composing experiment configs (Hydra) into typed, validated, plain mappings.

``compose_experiment("quadrotor_psi3", ["abstraction.eta=[0.04,0.05]"])`` is what
``python -m repro experiment=quadrotor_psi3 abstraction.eta=[0.04,0.05]`` runs on, inside
or outside a Hydra application.  Every group is composed on top of its schema
(:mod:`repro.base.schemas`, registered here as ``base_<group>``): the schemas are the one home
of the defaults, and :func:`validate` returns the merged config with every default filled
in.  :func:`repro.base.schemas.read` gives a group as its typed dataclass.  Nothing here instantiates a
``_target_``: configs are data.

Deprecated spellings (one release): ``relation.chi2_radius`` → ``relation.chi2_reading``,
``relation.u_prime`` → ``abstraction.u_prime``, ``spec.phi_letter`` → ``spec.sink_letter``;
:func:`validate` moves them with a :class:`FutureWarning`.
"""

from __future__ import annotations

import re
import warnings
from typing import Any, Mapping

from repro.base.immutable import thawed
from repro.base.schemas import CONFIG_GROUPS, GROUPS, TOP_LEVEL, RunSchema
from repro.errors import ConfigError

#: Deprecated key → its new home: (group, old key, new group, new key).
DEPRECATED = (("relation", "chi2_radius", "relation", "chi2_reading"),
              ("relation", "u_prime", "abstraction", "u_prime"),
              ("spec", "phi_letter", "spec", "sink_letter"))


def register() -> None:
    """Store the schemas in Hydra's ConfigStore: ``base_<group>`` in each group, ``base_config`` at the top."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    for group in CONFIG_GROUPS:
        cs.store(group=group, name=f"base_{group}", node=GROUPS[group])
    cs.store(name="base_config", node=RunSchema)
    for group, schema in GROUPS.items():                       # the old names, for user configs
        cs.store(group="schema", name=group, node=schema)


def compose_experiment(name: str, overrides: list[str] | tuple[str, ...] = ()) -> dict[str, Any]:
    """The composed, validated config of ``experiment=<name>`` as a plain dict (inside or outside Hydra).

    :func:`repro.framework.build.compose_run` gives it as the run's typed config instead (validated once).
    """
    return validate(compose_unvalidated(name, overrides))


def compose_unvalidated(name: str, overrides: list[str] | tuple[str, ...] = ()) -> Any:
    """The composition of ``experiment=<name>`` with ``overrides`` (Hydra's DictConfig), not yet validated."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    register()
    args = [f"experiment={name}", *overrides]
    try:
        if GlobalHydra.instance().is_initialized():
            cfg = compose("config", overrides=args)
        else:
            with initialize_config_module("repro.conf", version_base="1.3"):
                cfg = compose("config", overrides=args)
    except (HydraException, OmegaConfBaseException) as exc:
        raise composition_error(exc) from None
    return cfg


_QUOTED_KEY = (r"Could not override '([^']+)'", r"Could not append to config\. '([^']+)'",
               r"'([^']+)' does not exist", r"Could not find '(?:/?([^']+)/)?[^'/]+'",
               r"Could not load '(?:/?([^']+)/)?[^'/]+'", r"^(\S+) appears more than once")
#: OmegaConf's detail lines (the key is named elsewhere in the message).
_DETAIL = re.compile(r"^\s*(full_key:|object_type=|reference_type=)")


def composition_error(exc: BaseException) -> ConfigError:
    """Hydra's or OmegaConf's composition error as one paragraph naming the key (hints kept)."""
    text = str(exc).strip() or type(exc).__name__
    text = text.split("Config search path:")[0]
    lines, options = [], []
    for line in text.splitlines():
        if line.startswith("\t"):
            options.append(line.strip())
            continue
        if options:
            lines[-1] += " " + ", ".join(options)
            options = []
        if line.strip() and not _DETAIL.match(line):
            lines.append(line.strip())
    if options and lines:
        lines[-1] += " " + ", ".join(options)
    message = " ".join(lines)
    cause = exc.__cause__
    detail = str(getattr(cause, "msg", "") or "").strip().splitlines()
    if detail and detail[0] not in message:
        message += f": {detail[0]}"          # e.g. "Value 'many' of type 'str' could not be converted to Integer"
    key = getattr(cause, "full_key", None) or getattr(exc, "full_key", None)
    for pattern in _QUOTED_KEY:
        m = re.search(pattern, message)
        if m and m.group(1) and not key:
            key = m.group(1).strip("/").replace("/", ".")
    if not key:
        m = re.search(r"'([^']+)'", re.sub(r"^In '[^']*':\s*", "", message))
        key = m.group(1) if m else "overrides"
    fix = "check the key names and values (python -m repro --help lists the groups)"
    if "use +" in message:
        fix = "check the spelling of the key; add a new key with +key=value only where its schema has it"
    return ConfigError(message, key=str(key), fix=fix)


def validate(cfg: Any) -> dict[str, Any]:
    """Refuse unknown keys and wrong types (naming the key); return the merged plain config.

    Every group is merged into its schema, so the result holds every default; deprecated
    keys are moved to their new homes with a warning.

    Raises
    ------
    ConfigError
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    plain = _without_hydra(cfg)
    if not isinstance(plain, dict):
        raise ConfigError(f"a config is a mapping, got {type(plain).__name__}",
                          fix="write the config as YAML keys (group: {field: value})")
    for key in plain:
        if key not in GROUPS and key not in TOP_LEVEL:
            raise ConfigError(f"unknown top-level config key {key!r}", key=str(key),
                              fix=f"use one of {sorted(set(GROUPS) | TOP_LEVEL - {'hydra'})}")
    _move_deprecated(plain)
    out = dict(plain)
    for group, schema in GROUPS.items():
        node = plain.get(group)
        if node is None and group not in ("initial", "cache", "resources", "check"):
            continue
        try:
            merged = OmegaConf.merge(OmegaConf.structured(schema), node or {})
        except OmegaConfBaseException as exc:
            sub = getattr(exc, "full_key", None) or getattr(exc, "key", None)
            key = f"{group}.{sub}" if sub else group
            msg = str(getattr(exc, "msg", exc)).splitlines()[0]
            raise ConfigError(f"invalid config: {msg}", key=key,
                              fix=f"see the schema repro.base.schemas.{schema.__name__}") from None
        out[group] = OmegaConf.to_container(merged, resolve=True)
    return out


def _move_deprecated(cfg: dict[str, Any]) -> None:
    for group, old, new_group, new in DEPRECATED:
        node = cfg.get(group) or {}
        if not isinstance(node, dict) or node.get(old) is None:
            continue
        target = cfg.setdefault(new_group, {}) if new_group != group else node
        note = "" if target.get(new) in (None, node[old]) else f" (it replaces {new_group}.{new} = {target.get(new)!r})"
        warnings.warn(f"{group}.{old} is deprecated: use {new_group}.{new}{note}", FutureWarning, stacklevel=4)
        target[new] = node[old]
        node[old] = None


def _without_hydra(cfg: Any) -> Any:
    """The config as plain containers, resolved, without Hydra's own node (known only to a running Hydra)."""
    try:
        from omegaconf import DictConfig, OmegaConf
        if isinstance(cfg, DictConfig):
            return {k: OmegaConf.to_container(cfg[k], resolve=True) if OmegaConf.is_config(cfg[k]) else cfg[k]
                    for k in cfg.keys() if k != "hydra"}
    except ImportError:  # pragma: no cover
        pass
    return {k: thawed(v) for k, v in cfg.items() if k != "hydra"} if isinstance(cfg, Mapping) else cfg


def plain_without_hydra(cfg: Any) -> Any:
    """A composed config as plain containers, resolved, without Hydra's own node (what a run reads)."""
    return _without_hydra(cfg)


def plain_config(cfg: Any) -> Any:
    """A DictConfig (or anything mapping-like) as plain Python containers."""
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf
        if isinstance(cfg, (DictConfig, ListConfig)):
            return OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover
        pass
    return cfg
