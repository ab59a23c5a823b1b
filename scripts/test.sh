#!/usr/bin/env bash
# The test command: set up (idempotent), build, run every test.
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -k statics -x`.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/bootstrap.sh"
# shellcheck disable=SC1091
. "$ROOT/scripts/env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
cd "$ROOT"
exec python -m pytest "$@"
