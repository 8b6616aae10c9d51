#!/usr/bin/env bash
# Writes every USD format with furgather and opens each with Pixar's USD
# (usd-core from the Python registry, in a virtual environment under target/).
# Usage: tools/usd_interop.sh [FURGATHER_BINARY]   (default: a release build)
set -euo pipefail
cd "$(dirname "$0")/.."
bin="${1:-}"
if [ -z "$bin" ]; then
  cargo build --release --quiet
  bin=target/release/furgather
fi
venv=target/usd-venv
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/pip" install --quiet --disable-pip-version-check "usd-core==26.11"
"$venv/bin/python" tools/usd_interop.py "$bin" presets/default.toml presets/bunny.toml presets/flattened.toml
