"""The floor everything stands on: typed config schemas, the ``REPRO_*`` environment settings,
progress output and leaving a process (with :mod:`repro.errors`).  Imports nothing else of ``repro``."""
