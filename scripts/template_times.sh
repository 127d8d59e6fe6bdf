#!/usr/bin/env bash
# The template crate (templates/robot) as a user meets it, on a clean clone of this
# repository's HEAD:
#   scripts/template_times.sh [WORKDIR]
# prints seconds for: a clean `cargo build --release` of the template (its own target folder,
# nothing shared with stride's), its `cargo run --release`, and the rebuild after a new model
# file (a copy of stride's spring_mass_hopper.toml) is dropped into its model/, with the
# packages that rebuild compiled (only the template itself). Run it on an otherwise idle
# machine: other builds share the cores.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
work="${1:-$(mktemp -d)}"
rm -rf "$work/stride"
git clone -q "$repo" "$work/stride"
cd "$work/stride/templates/robot"
secs() { local t0; t0=$(date +%s.%N); "$@" >/dev/null 2>"$work/log"; echo "$(date +%s.%N) - $t0" | bc; }
echo "clean cargo build --release of the template: $(secs cargo build --release) s"
echo "cargo run --release: $(secs cargo run --release) s"
cp ../../model/spring_mass_hopper.toml model/hopper.toml
echo "a new model file: rebuild $(secs cargo build --release) s"
echo "compiled: $(grep Compiling "$work/log" | sed 's/^ *Compiling //' | paste -sd, -)"
./target/release/my-robot hopper "$work/hopper.svg" >/dev/null 2>&1 || true
grep -q 'pub mod hopper' target/release/build/my-robot-*/out/models.rs
