#!/usr/bin/env bash
# Set up (if needed) and run the main job on its default config.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=egl
B2M=.venv/bin/b2m
if $B2M reproduce --help >/dev/null 2>&1; then
  exec $B2M reproduce --out results/ "$@"
fi
# Until the experiment pipeline lands: the default datasets and their contact sheets.
for t in pick-and-drop push; do
  [ -f data/$t.hdf5 ] || $B2M collect demos --task $t --out data/$t.hdf5
  $B2M inspect data/$t.hdf5
done
[ -f data/explore.hdf5 ] || $B2M collect explore --out data/explore.hdf5
$B2M inspect data/explore.hdf5
