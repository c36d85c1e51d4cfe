"""``python -m lbspline_rs``: print the version and run a short self-check of the B-spline layer."""

from __future__ import annotations

import sys

from .selfcheck import main

if __name__ == "__main__":
    sys.exit(main())
