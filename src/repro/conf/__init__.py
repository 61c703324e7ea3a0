"""Hydra config groups of repro (YAML files shipped with the package).

Every group file starts from its schema (``defaults: [base_<group>, _self_]``); the schemas
are stored in Hydra's ConfigStore when this package is imported, which
``initialize_config_module("repro.conf")`` and ``@hydra.main(config_path="conf")`` both do,
so that any composition of these files finds them.
"""

from repro.framework.config import register

register()
