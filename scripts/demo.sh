#!/usr/bin/env bash
# Sets up (scripts/setup.sh: quick when nothing changed), then runs the main job: the
# reach-and-grasp demo on its default scene.
#
# Usage: scripts/demo.sh [gpis-grasp demo OPTIONS...]   e.g. scripts/demo.sh --object box
# Environment: GPIS_GRASP_SKIP_SETUP=1 skips the setup step (the demo then runs whatever .venv
# holds).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$here"
[ "${GPIS_GRASP_SKIP_SETUP:-0}" = 1 ] || ./scripts/setup.sh
exec .venv/bin/gpis-grasp demo "$@"
