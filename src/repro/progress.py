"""When to show progress bars (one home for the rule)."""

from __future__ import annotations

import os
import sys


def progress_enabled() -> bool:
    """Progress bars are on for interactive terminals and off in CI."""
    return sys.stderr.isatty() and not os.environ.get("CI")
