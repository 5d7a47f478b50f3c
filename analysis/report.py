"""The full report (Table I, Figures 4–9, claims checklist) of a results directory.

    python analysis/report.py RESULTS_DIR [--out DIR] [--threshold TASK=RETURN ...]

The same as ``mbtrpo report``; see :mod:`mbtrpo.report.build`.
"""

from __future__ import annotations

import sys

from mbtrpo.report import main

if __name__ == "__main__":
    sys.exit(main())
