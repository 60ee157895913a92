"""
Helpers for tools/setup.sh, run with the venv's Python.

Subcommands:
    check-lock REQUIREMENTS_IN LOCK   every direct requirement has an exact pin in LOCK
    verify-pins LOCK                  the running interpreter has exactly LOCK's versions
    repair-cmake PREFIX               point the wheels' CMake include paths at this machine
    list-packages SRC_DIR             print '<name><TAB><path>' of each package under SRC_DIR
    hash-packages WS_DIR NAME=PATH... print '<name> <sha256>' of each package directory
"""

import hashlib
import importlib.metadata
import os
import re
import sys
import sysconfig
import xml.etree.ElementTree as ElementTree

# Include paths baked into the message wheels' exported CMake targets (manylinux build image).
MANYLINUX_PYTHON_INCLUDE = '/opt/python/cp311-cp311/include/python3.11'
MANYLINUX_NUMPY_INCLUDE = (
    '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include')

_NAME = re.compile(r'^\s*([A-Za-z0-9][A-Za-z0-9._-]*)')
_SKIP_DIRS = {'__pycache__', '.pytest_cache', '.mypy_cache', '.hypothesis', '.git'}


def normalize(name):
    """Return the PEP 503 normalized form of a distribution name."""
    return re.sub(r'[-_.]+', '-', name).lower()


def read_requirements(path):
    """Return [(normalized name, line)] of the requirement lines of path."""
    result = []
    with open(path, encoding='utf-8') as f:
        for line in f:
            line = line.split('#', 1)[0].strip()
            if not line or line.startswith('-'):
                continue
            match = _NAME.match(line)
            if match:
                result.append((normalize(match.group(1)), line))
    return result


def read_lock(path):
    """Return {normalized name: version} of the 'name==version' lines of path."""
    pins = {}
    for name, line in read_requirements(path):
        if '==' not in line:
            raise SystemExit(f'{path}: not an exact pin: {line!r}')
        pins[name] = line.split('==', 1)[1].split(';', 1)[0].strip()
    return pins


def check_lock(requirements_in, lock):
    """Fail unless every requirement of requirements_in is pinned in lock."""
    pins = read_lock(lock)
    missing = [line for name, line in read_requirements(requirements_in) if name not in pins]
    if missing:
        print(f'{lock} has no pin for: {", ".join(missing)}; regenerate it (see its header)',
              file=sys.stderr)
        return 1
    print(f'{lock}: {len(pins)} exact pins cover every requirement of {requirements_in}')
    return 0


def verify_pins(lock):
    """Fail unless every distribution of lock is installed at exactly its pinned version."""
    wrong = []
    for name, version in sorted(read_lock(lock).items()):
        try:
            installed = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            installed = None
        if installed != version:
            wrong.append(f'{name}=={version} (installed: {installed})')
    if wrong:
        print('installed versions differ from the lock: ' + '; '.join(wrong), file=sys.stderr)
        return 1
    print(f'all {len(read_lock(lock))} pinned versions installed')
    return 0


def repair_cmake(prefix):
    """Rewrite the manylinux include paths in <prefix>/share/*/cmake/*.cmake."""
    import numpy
    python_include = sysconfig.get_paths()['include']
    numpy_include = numpy.get_include()
    for path, header in ((python_include, 'Python.h'), (numpy_include, 'numpy/arrayobject.h')):
        if not os.path.isfile(os.path.join(path, header)):
            print(f'{header} not found in {path}', file=sys.stderr)
            return 1
    share = os.path.join(prefix, 'share')
    changed = 0
    for package in sorted(os.listdir(share)):
        cmake_dir = os.path.join(share, package, 'cmake')
        if not os.path.isdir(cmake_dir):
            continue
        for filename in sorted(os.listdir(cmake_dir)):
            if not filename.endswith('.cmake'):
                continue
            path = os.path.join(cmake_dir, filename)
            with open(path, encoding='utf-8') as f:
                text = f.read()
            new = text.replace(MANYLINUX_NUMPY_INCLUDE, numpy_include)
            new = new.replace(MANYLINUX_PYTHON_INCLUDE, python_include)
            if new != text:
                with open(path, 'w', encoding='utf-8') as f:
                    f.write(new)
                changed += 1
    print(f'{changed} CMake files repaired (python: {python_include}; numpy: {numpy_include})')
    return 0


def list_packages(src_dir):
    """Print name and path of every package.xml under src_dir, as colcon would find them."""
    base = os.path.dirname(os.path.abspath(src_dir))
    found = {}
    for dirpath, dirnames, filenames in os.walk(src_dir):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith('.') and d not in _SKIP_DIRS)
        if 'COLCON_IGNORE' in filenames or 'AMENT_IGNORE' in filenames:
            dirnames[:] = []
            continue
        if 'package.xml' in filenames:
            dirnames[:] = []
            name = ElementTree.parse(os.path.join(dirpath, 'package.xml')).findtext('name')
            if not name:
                print(f'{dirpath}/package.xml has no <name>', file=sys.stderr)
                return 1
            found[name.strip()] = os.path.relpath(dirpath, base)
    for name, path in sorted(found.items()):
        print(f'{name}\t{path}')
    return 0


def hash_directory(path):
    """Return a sha256 over the relative names, modes and contents of the files of path."""
    digest = hashlib.sha256()
    for dirpath, dirnames, filenames in os.walk(path):
        dirnames[:] = sorted(d for d in dirnames
                             if d not in _SKIP_DIRS and not d.endswith('.egg-info'))
        for filename in sorted(filenames):
            if filename.endswith('.pyc'):
                continue
            full = os.path.join(dirpath, filename)
            rel = os.path.relpath(full, path)
            digest.update(rel.encode() + b'\0')
            digest.update(b'x' if os.access(full, os.X_OK) else b'-')
            if os.path.islink(full):
                digest.update(os.readlink(full).encode())
            elif os.path.isfile(full):
                with open(full, 'rb') as f:
                    digest.update(hashlib.sha256(f.read()).digest())
    return digest.hexdigest()


def hash_packages(ws_dir, specs):
    """Print '<name> <hash>' for every 'name=relative/path' of specs."""
    for spec in specs:
        name, rel = spec.split('=', 1)
        print(name, hash_directory(os.path.join(ws_dir, rel)))
    return 0


def main(argv):
    """Dispatch to a subcommand; return the exit code."""
    commands = {
        'check-lock': lambda args: check_lock(*args),
        'verify-pins': lambda args: verify_pins(*args),
        'repair-cmake': lambda args: repair_cmake(*args),
        'list-packages': lambda args: list_packages(*args),
        'hash-packages': lambda args: hash_packages(args[0], args[1:]),
    }
    if not argv or argv[0] not in commands:
        print(__doc__, file=sys.stderr)
        return 2
    return commands[argv[0]](argv[1:])


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
