#!/usr/bin/env bash
# The README's run command: installs the system libraries (idempotent), builds sg-slam in
# release mode and runs `sg-slam demo` (synthetic data generated on the fly; nothing to
# download). Extra arguments go to the demo (`./scripts/demo.sh --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-system-deps.sh
if ! command -v cargo >/dev/null 2>&1; then
  echo "error: cargo not found. Install Rust (stable) from https://rustup.rs first." >&2
  exit 1
fi
exec cargo run --release --bin sg-slam -- demo "$@"
