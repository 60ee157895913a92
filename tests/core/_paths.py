"""Paths of the repository's parameter files, for the core tests."""

import os

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PARAMS = os.path.join(ROOT, 'params')
VESSELS = os.path.join(PARAMS, 'vessels.yaml')
CORE_SRC = os.path.join(ROOT, 'ros_ws', 'src', 'usv_formation')


def formation_file(name):
    """Path of ``params/formations/<name>.yaml``."""
    return os.path.join(PARAMS, 'formations', f'{name}.yaml')
