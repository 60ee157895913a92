"""Make the core importable from a bare checkout (PYTHONPATH) or an installed workspace."""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

try:
    import usv_formation  # noqa: F401
except ImportError:
    from _paths import CORE_SRC

    sys.path.insert(0, CORE_SRC)
