#!/usr/bin/env bash
# The test command: set up (idempotent), build, run every test.
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -k statics -x`.
# The suite runs on two pytest-xdist workers per core (at most 8; CDLR_TEST_WORKERS=N to choose,
# 0 for a single process): the DDS tests reserve their own domains, and a graph test keeps about
# one core busy at most (discovery, the lockstep hand-over between processes wait on each other),
# so one worker per core left the machine half idle (docs/testing.md#time). --no-loadscope-reorder:
# the modules go out in conftest.py's order (heaviest first), not xdist's (most tests first), which
# started the longest modules late and left one worker running them alone at the end.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/bootstrap.sh"
# shellcheck disable=SC1091
. "$ROOT/scripts/env.sh"
cd "$ROOT"
# the cores: nproc counts OMP_NUM_THREADS, which env.sh sets to 1 (one BLAS thread per process)
cores="$(OMP_NUM_THREADS='' OMP_THREAD_LIMIT='' nproc)"
workers="${CDLR_TEST_WORKERS:-$(n=$((2 * cores)); echo $((n > 8 ? 8 : n)))}"
if [ "$workers" -gt 0 ]; then
  exec python -m pytest -n "$workers" --dist loadscope --no-loadscope-reorder "$@"
fi
exec python -m pytest "$@"
