#!/usr/bin/env bash
# Fails when a crate of the workspace declares a dependency that its code does not use
# (cargo-machete, which reads the sources: about a second, no build). Installs cargo-machete
# with `cargo install --locked` when it is missing or another version.
#
# Pinned at 0.9.1: 0.10.1 does not compile on Rust 1.95 (its `Path::is_empty` call resolves
# to the unstable std method). A dependency that only a macro or a build step uses, which
# cargo-machete cannot see, goes in `[package.metadata.cargo-machete] ignored = [...]` of
# that crate.
set -euo pipefail
cd "$(dirname "$0")/.."
version="0.9.1"
if ! cargo machete --version 2>/dev/null | grep -qw "$version"; then
  echo "check-unused-deps: installing cargo-machete $version" >&2
  # Its own target dir: the workspace's CARGO_TARGET_DIR and profiles do not apply.
  env -u CARGO_TARGET_DIR cargo install --quiet --locked --version "$version" cargo-machete
fi
cargo machete
