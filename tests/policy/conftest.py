"""Make the core and usv_policy importable from a bare checkout or an installed workspace."""

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

for package in ('usv_formation', 'usv_policy'):
    try:
        __import__(package)
    except ImportError:
        sys.path.insert(0, os.path.join(ROOT, 'ros_ws', 'src', package))
