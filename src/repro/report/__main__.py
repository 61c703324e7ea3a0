"""``python -m repro.report``: the paper's report from the latest tracked runs."""

import sys

from repro.report.paper import main

if __name__ == "__main__":
    sys.exit(main())
