#!/usr/bin/env bash
# Set up (if needed) and run the main job on its default config: `b2m reproduce --out results/`
# (preset `paper`). Extra arguments go to `b2m reproduce` (e.g. `--preset quick`, `--out elsewhere/`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL=egl
exec .venv/bin/b2m reproduce --out results/ "$@"
