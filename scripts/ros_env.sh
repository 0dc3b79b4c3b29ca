# shellcheck shell=bash
# Source this file (bash) to use the project's PyPI ROS 2 (Kilted) from .venv:
#
#     scripts/setup_python.sh && source scripts/ros_env.sh
#
# What rclpy from the PyPI `ros-*` wheels needs (found by trying, rclpy 9.1.2,
# rmw_fastrtps_cpp 9.3.3, Fast DDS 3.2.3, CPython 3.11):
#
# * Nothing, strictly, when started as `.venv/bin/python`: the wheel
#   `ros-wheels-bootstrapper` installs a .pth hook that, at interpreter start,
#   puts `.venv/lib` and every `site-packages/ros_*.libs` on LD_LIBRARY_PATH
#   and re-execs the interpreter once (guard variable
#   `_ROS_WHEELS_BOOTSTRAP_COMPLETE=1`). `rclpy.init()`, pub/sub and
#   `rclpy.serialization.serialize_message` then work with an empty
#   environment (`env -i`).
# * Pitfall: if `_ROS_WHEELS_BOOTSTRAP_COMPLETE=1` is inherited but
#   LD_LIBRARY_PATH is not, `import rclpy` fails with
#   "librcl_action.so: cannot open shared object file". This file sets both,
#   consistently, so no re-exec happens and non-Python programs linking the
#   ROS libraries find them too.
# * RMW_IMPLEMENTATION is not required: the wheels only ship rmw_fastrtps_cpp,
#   which is the default. Asking for another one (rmw_cyclonedds_cpp) fails at
#   `rclpy.init()` with "Expected RMW implementation identifier ...". We set it
#   to rmw_fastrtps_cpp explicitly, so a value left over from a system ROS
#   install cannot leak in.
# * AMENT_PREFIX_PATH is not needed by rclpy itself, but ament_index_python
#   raises "Environment variable 'AMENT_PREFIX_PATH' is not set or empty"
#   without it. The venv is an ament prefix (`.venv/share/ament_index`), so
#   it is set to the venv.
# * ROS_DOMAIN_ID is left alone (default 0). Tests set their own.
# * The ros2 CLI (ros2cli) and rosidl_runtime_py are not among the installed
#   wheels.

_haltere_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_haltere_venv="$_haltere_root/.venv"

if [[ ! -x "$_haltere_venv/bin/python" ]]; then
    echo "ros_env.sh: $_haltere_venv is missing; run scripts/setup_python.sh first" >&2
    unset _haltere_root _haltere_venv
    return 1 2>/dev/null || exit 1
fi

_haltere_site="$(echo "$_haltere_venv"/lib/python3.*/site-packages)"
_haltere_ld="$_haltere_venv/lib"
for _d in "$_haltere_site"/ros_*.libs; do
    [[ -d "$_d" ]] && _haltere_ld="$_haltere_ld:$_d"
done

export VIRTUAL_ENV="$_haltere_venv"
case ":$PATH:" in
    *":$_haltere_venv/bin:"*) ;;
    *) export PATH="$_haltere_venv/bin:$PATH" ;;
esac
case ":${LD_LIBRARY_PATH:-}:" in
    *":$_haltere_venv/lib:"*) ;;
    *) export LD_LIBRARY_PATH="$_haltere_ld${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" ;;
esac
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
export AMENT_PREFIX_PATH="$_haltere_venv"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp

unset _haltere_root _haltere_venv _haltere_site _haltere_ld _d
