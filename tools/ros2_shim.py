#!/usr/bin/env python3
# USV_ROS2_SHIM: tools/setup.sh installs this file as .venv/bin/ros2 where no real ros2cli is
# present (ros2cli is not published on PyPI). Only `ros2 run` is implemented.
"""
Minimal `ros2` command: `ros2 run <package> <executable> [args...]`, resolved like ros2run.

The package prefix comes from the ament index (AMENT_PREFIX_PATH); the executable is the
executable file named <executable> under <prefix>/lib/<package>. It replaces this process
(os.execv) with every remaining argument passed through unchanged. Every other verb needs a
full ROS 2 Jazzy install and is refused with one line on stderr and exit code 2.
"""

import os
import shlex
import sys

USAGE = """usage: ros2 run [-h] [--prefix PREFIX] package_name executable_name [argv ...]

This is the USV workspace's minimal `ros2` (ros2cli is not on PyPI): only `run` is
implemented, resolved like ros2run (ament index, then <prefix>/lib/<package>/<executable>).
Other verbs (topic, node, param, service, bag, launch, ...) need a full ROS 2 Jazzy install;
`ros2 run usv_tools echo --ros-args -p topic:=/name` stands in for `ros2 topic echo`.
"""

RUN_USAGE = 'usage: ros2 run [-h] [--prefix PREFIX] package_name executable_name [argv ...]'


class PackageNotFound(Exception):
    """The package is not in the ament index."""


class MultipleExecutables(Exception):
    """Several executables of that name exist under lib/<package>."""

    def __init__(self, paths):
        super().__init__(paths)
        self.paths = paths


def get_prefix_path(package_name):
    """Return the install prefix of package_name from the ament index, or None."""
    from ament_index_python.packages import get_package_prefix
    from ament_index_python.packages import PackageNotFoundError
    try:
        return get_package_prefix(package_name)
    except (PackageNotFoundError, ValueError):
        return None


def get_executable_paths(package_name):
    """Return every executable file under <prefix>/lib/<package_name>, as ros2run does."""
    prefix_path = get_prefix_path(package_name)
    if prefix_path is None:
        raise PackageNotFound(package_name)
    base_path = os.path.join(prefix_path, 'lib', package_name)
    executable_paths = []
    for dirpath, dirnames, filenames in os.walk(base_path):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith('.'))
        for filename in sorted(filenames):
            path = os.path.join(dirpath, filename)
            if os.path.isfile(path) and os.access(path, os.X_OK):
                executable_paths.append(path)
    return executable_paths


def get_executable_path(package_name, executable_name):
    """Return the path of executable_name of package_name, or None when there is none."""
    paths = [p for p in get_executable_paths(package_name)
             if os.path.basename(p) == executable_name]
    if len(paths) > 1:
        raise MultipleExecutables(paths)
    return paths[0] if paths else None


def run(argv):
    """Implement `ros2 run`; return an exit code or exec the executable."""
    prefix = None
    while argv and argv[0].startswith('-'):
        option = argv.pop(0)
        if option in ('-h', '--help'):
            print(RUN_USAGE)
            return 0
        if option == '--prefix' and argv:
            prefix = argv.pop(0)
        elif option.startswith('--prefix='):
            prefix = option[len('--prefix='):]
        else:
            print(f'ros2 run: error: unrecognized option {option!r}\n{RUN_USAGE}',
                  file=sys.stderr)
            return 2
    if len(argv) < 2:
        print(f'{RUN_USAGE}\nros2 run: error: the following arguments are required: '
              'package_name, executable_name', file=sys.stderr)
        return 2
    package_name, executable_name, rest = argv[0], argv[1], argv[2:]
    try:
        path = get_executable_path(package_name, executable_name)
    except PackageNotFound:
        print(f"Package '{package_name}' not found", file=sys.stderr)
        return 1
    except MultipleExecutables as e:
        print('Multiple executables found: ' + ', '.join(e.paths), file=sys.stderr)
        return 1
    if path is None:
        print('No executable found', file=sys.stderr)
        return 1
    cmd = [path] + rest
    if prefix is not None:
        cmd = shlex.split(prefix) + cmd
    sys.stdout.flush()
    try:
        if prefix is not None:
            os.execvp(cmd[0], cmd)
        os.execv(path, cmd)
    except OSError as e:
        print(f"ros2 run: cannot execute '{cmd[0]}': {e.strerror}", file=sys.stderr)
        return 1
    return 1  # not reached


def main(argv=None):
    """Dispatch on the verb; return the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help'):
        print(USAGE, end='')
        return 0 if argv else 2
    verb, rest = argv[0], argv[1:]
    if verb == 'run':
        return run(rest)
    print(f"ros2 {verb}: not available here: this 'ros2' is the workspace's minimal shim "
          "(only 'ros2 run'); ros2cli is not on PyPI, so 'ros2 "
          f"{verb}' needs a full ROS 2 Jazzy install", file=sys.stderr)
    return 2


if __name__ == '__main__':
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(130)
