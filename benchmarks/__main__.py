"""``python -m benchmarks``: see :mod:`benchmarks`."""

from __future__ import annotations

import sys

from .run import main

sys.exit(main())
