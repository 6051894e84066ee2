#!/usr/bin/env bash
# Sets up, then runs the main job: the reach-and-grasp demo on its default scene.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$here"
[ "${GPIS_GRASP_SKIP_SETUP:-0}" = 1 ] || ./scripts/setup.sh
exec .venv/bin/gpis-grasp demo "$@"
