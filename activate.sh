# Source this file (bash or zsh), from any directory:   source activate.sh
# It activates the repository's venv (.venv, made by `make setup`), puts the venv on
# AMENT_PREFIX_PATH and CMAKE_PREFIX_PATH (the PyPI ROS 2 Jazzy wheels install there) and
# sources the colcon overlay ros_ws/install/setup.sh, so that `ros2 run <pkg> <exe>` and the
# workspace's Python packages work in this shell. With a native ROS 2 Jazzy sourced and no
# .venv, it sources only the overlay. It changes no shell options (no `set -e`).

if [ -n "${BASH_SOURCE:-}" ]; then
  _usv_root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
elif [ -n "${ZSH_VERSION:-}" ]; then
  # shellcheck disable=SC2296
  _usv_root="$(cd "$(dirname "${(%):-%x}")" && pwd)"
else
  _usv_root="$(pwd)"
fi

_usv_prepend() {
  # _usv_prepend VAR DIR: put DIR in front of the ':'-list VAR unless it is on it already
  # (so that sourcing twice keeps the overlay in front of the venv).
  eval "_usv_value=\"\${$1:-}\""
  case ":${_usv_value}:" in
    *":$2:"*) ;;
    *) eval "export $1=\"\$2\${_usv_value:+:\${_usv_value}}\"" ;;
  esac
  unset _usv_value
}

_usv_activate() {
  if [ -x "${_usv_root}/.venv/bin/python" ]; then
    # shellcheck disable=SC1091
    . "${_usv_root}/.venv/bin/activate" || return 1
    _usv_prepend AMENT_PREFIX_PATH "${VIRTUAL_ENV}"
    _usv_prepend CMAKE_PREFIX_PATH "${VIRTUAL_ENV}"
  elif [ -z "${ROS_DISTRO:-}" ]; then
    echo "activate.sh: ${_usv_root}/.venv does not exist: run 'make setup' first" >&2
    return 1
  fi
  if [ -f "${_usv_root}/ros_ws/install/setup.sh" ]; then
    # The overlay's generated scripts know their own location; COLCON_CURRENT_PREFIX must not
    # point elsewhere while they run.
    unset COLCON_CURRENT_PREFIX
    # shellcheck disable=SC1091
    . "${_usv_root}/ros_ws/install/setup.sh" || return 1
  else
    echo "activate.sh: ros_ws is not built yet (no ros_ws/install/setup.sh): run 'make setup'" >&2
    return 1
  fi
}

# colcon's generated scripts are not `set -u` safe: lift nounset while they run, then restore.
case "$-" in *u*) _usv_nounset=1; set +u ;; *) _usv_nounset= ;; esac
if _usv_activate; then _usv_status=0; else _usv_status=1; fi
if [ -n "${_usv_nounset}" ]; then set -u; fi
unset _usv_nounset
unset -f _usv_activate _usv_prepend
unset _usv_root
if [ "${_usv_status}" -ne 0 ]; then unset _usv_status; return 1; fi
unset _usv_status
