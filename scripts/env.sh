# Source this file (bash) to use the colcon install of hybrid_robot_dynamics
# together with the ROS 2 Jazzy wheels that live in .venv:
#
#     make build && source scripts/env.sh
#
# It sources install/setup.bash, puts .venv/bin first on PATH and appends the
# venv prefix to AMENT_PREFIX_PATH. The last step matters: the ROS wheels install
# their ament index and share/ directories (std_msgs, rclpy, ...) under .venv,
# which install/setup.bash does not know about, so without it
# ament_index_python's get_package_share_directory('std_msgs') fails.

if [ -z "${BASH_VERSION:-}" ]; then
  echo "scripts/env.sh: please source this from bash" >&2
  return 1 2>/dev/null || exit 1
fi

_hrd_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

if [ ! -f "$_hrd_root/install/setup.bash" ]; then
  echo "scripts/env.sh: $_hrd_root/install/setup.bash not found; run 'make build' first" >&2
  unset _hrd_root
  return 1 2>/dev/null || exit 1
fi

# colcon's setup scripts reference unset variables; don't trip `set -u` callers.
_hrd_had_u=0; case $- in *u*) _hrd_had_u=1; set +u;; esac
# shellcheck disable=SC1091
source "$_hrd_root/install/setup.bash"
[ "$_hrd_had_u" = 1 ] && set -u

case ":${PATH}:" in
  *":$_hrd_root/.venv/bin:"*) ;;
  *) export PATH="$_hrd_root/.venv/bin${PATH:+:$PATH}" ;;
esac
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$_hrd_root/.venv:"*) ;;
  *) export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$_hrd_root/.venv" ;;
esac

unset _hrd_root _hrd_had_u
