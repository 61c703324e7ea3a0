"""The floor everything stands on: typed config schemas, the ``REPRO_*`` environment settings and
progress output (with :mod:`repro.errors`).  Imports nothing else of ``repro``."""
