"""
Print the packages of the workspace overlay and their executables, from the ament index.

`make run` runs this until the mission runner (`ros2 run usv_tools mission`) exists.
Each line of the output is `<package>: <executable> ...` for the packages that are
installed under ros_ws/install; `ros2 run <package> <executable>` starts one.
"""

import os
import sys


def main():
    """Print the overlay's packages and executables; return the exit code."""
    from ament_index_python.packages import get_package_prefix
    from ament_index_python.packages import get_packages_with_prefixes

    install = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                           'ros_ws', 'install')
    packages = {name: prefix for name, prefix in get_packages_with_prefixes().items()
                if os.path.abspath(prefix).startswith(install + os.sep)}
    if not packages:
        print(f'no workspace packages on AMENT_PREFIX_PATH (is {install} sourced? '
              'run: source activate.sh)', file=sys.stderr)
        return 1
    print(f'ROS 2 workspace overlay {install}: {len(packages)} packages')
    for name in sorted(packages):
        lib = os.path.join(get_package_prefix(name), 'lib', name)
        executables = sorted(
            entry for entry in (os.listdir(lib) if os.path.isdir(lib) else [])
            if os.path.isfile(os.path.join(lib, entry))
            and os.access(os.path.join(lib, entry), os.X_OK))
        print(f'  {name}: {" ".join(executables) if executables else "(no executables)"}')
    print('start one with: ros2 run <package> <executable> [--ros-args -p name:=value ...]')
    return 0


if __name__ == '__main__':
    sys.exit(main())
