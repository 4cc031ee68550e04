#!/usr/bin/env bash
# The main job: builds the dashboard if needed, then builds (with the
# dashboard inside) and runs the server on the digital twin with the camera;
# it prints the dashboard URL. Arguments go to fingerlab-server, e.g.
#   bash scripts/serve.sh --config deploy/twin.toml
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/web.sh
exec cargo run --release --locked -p fingerlab-server -- "$@"
