# Source me: activates .venv and the built workspace (after scripts/bootstrap.sh).
_cdlr_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
. "${CDLR_VENV:-$_cdlr_root/.venv}/bin/activate"
# The PyPI wheels install the ament index under the venv prefix.
export AMENT_PREFIX_PATH="${VIRTUAL_ENV}${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# colcon's setup scripts reference unset variables; relax nounset while sourcing.
_cdlr_u=$-; set +u
# shellcheck disable=SC1091
. "$_cdlr_root/ros2_ws/install/setup.bash"
case $_cdlr_u in *u*) set -u;; esac
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# One BLAS thread per process: the nodes and the fits multiply small matrices, and OpenBLAS's
# spinning threads, one per core in every process, thrash a machine that runs several of them: the
# estimator's tests took 157 s beside another job, 2.7 s with one thread (docs/testing.md#time).
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}" OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
export MKL_NUM_THREADS="${MKL_NUM_THREADS:-1}"
# The transport (cdlr_bag.transport, docs/install.md#transport): UDP on 127.0.0.1 only, no shared
# memory, unless CDLR_TRANSPORT=shm. On a refusal, rmw's localhost-only setup: nothing leaves the machine.
if _cdlr_t="$(python -m cdlr_bag.transport --exports)"; then
  eval "$_cdlr_t"
else
  echo "env.sh: transport refused (above); using ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" >&2
  export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; unset FASTRTPS_DEFAULT_PROFILES_FILE
fi
unset _cdlr_t
# The executables where `ros2 run <pkg> <exe>` finds them, on PATH: the PyPI set-up has no `ros2`
# command, and the README's commands (graph, play, experiments, design, ...) are typed as they are.
for _cdlr_bin in "$_cdlr_root"/ros2_ws/install/cdlr_*/lib/cdlr_*; do
  case ":$PATH:" in *":$_cdlr_bin:"*) ;; *) [ -d "$_cdlr_bin" ] && PATH="$_cdlr_bin:$PATH";; esac
done
export PATH
unset _cdlr_bin
unset _cdlr_u
