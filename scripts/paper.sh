#!/usr/bin/env bash
# The project's main job: the paper's scenario end to end.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run --release --quiet -p tvset-core --example paper
