"""The refined controller outside the tool: ``npz`` tables with a numpy-only runtime
(:mod:`~repro.export.runtime`, copied next to them) and C99 source
(:mod:`~repro.export.controller`)."""

from repro.export.controller import ControllerExport, export_controller

__all__ = ["ControllerExport", "export_controller"]
