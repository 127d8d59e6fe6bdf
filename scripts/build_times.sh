#!/usr/bin/env bash
# The first build and the edit loop, measured on a clean clone of this repository's HEAD:
#   scripts/build_times.sh [WORKDIR]
# prints seconds for: a clean `cargo build --release` (with --timings; the report is left in
# WORKDIR/stride/target/cargo-timings), a one-number edit (`m` 5.0 -> 5.25) rebuilt plus
# `stride gait`, a structural edit (both thigh masses -a/2 -> -a/3) rebuilt plus
# `stride gait`, and a new model file (a copy of spring_mass_hopper.toml) rebuilt.
# Run it on an otherwise idle machine: other builds share the cores.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
work="${1:-$(mktemp -d)}"
rm -rf "$work/stride"
git clone -q "$repo" "$work/stride"
cd "$work/stride"
secs() { local t0; t0=$(date +%s.%N); "$@" >/dev/null 2>&1; echo "$(date +%s.%N) - $t0" | bc; }
model=model/telescopic_biped.toml
echo "clean cargo build --release --timings: $(secs cargo build --release --timings) s"
sed -i 's/^m = { value = 5.0,/m = { value = 5.25,/' "$model"
grep -q 'value = 5.25' "$model"
echo "m 5.0 -> 5.25: rebuild $(secs cargo build --release) s, stride gait $(secs ./target/release/stride gait) s"
sed -i 's|at = \["-a/2", 0\]|at = ["-a/3", 0]|' "$model"
grep -q -- '-a/3' "$model"
echo "thigh masses -a/2 -> -a/3: rebuild $(secs cargo build --release) s, stride gait $(secs ./target/release/stride gait) s"
cp model/spring_mass_hopper.toml model/hopper_copy.toml
touch build.rs
echo "a new model file: rebuild $(secs cargo build --release) s"
./target/release/stride models | grep -q hopper_copy
