"""``make native``: the compiled kernel (:mod:`etswarm.bus.build`), run from a checkout.

Usage: ``python tools/native.py [--force | --clean]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from etswarm.bus.build import main

if __name__ == "__main__":
    sys.exit(main())
