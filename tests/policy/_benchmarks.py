"""Load a script of ``benchmarks/`` (not a package) as a module, for its tests."""

import importlib.util
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BENCHMARKS = os.path.join(ROOT, 'benchmarks')


def load_benchmark(name):
    """Return ``benchmarks/<name>.py`` imported as the module ``name``.

    The scripts' directory goes on ``sys.path`` as it does for a script run from it, so that
    one script imports another (``known_plans`` the sets of ``formation_sets``).
    """
    if BENCHMARKS not in sys.path:
        sys.path.append(BENCHMARKS)
    spec = importlib.util.spec_from_file_location(name, os.path.join(BENCHMARKS, f'{name}.py'))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
