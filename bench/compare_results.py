#!/usr/bin/env python3
"""Compares two `results.json` of `stride reproduce` field by field (optional; stdlib only).

    python3 bench/compare_results.py OLD/results.json NEW/results.json [--top N] [--all]

For every numeric field (array indices folded, so `/ftc/cases/N/steps/N/foot_length` is one
field) it prints the largest relative difference and the pair of values where it occurs,
largest first; then the fields whose non-numeric values differ and the keys only one side has.
Timings (`/timing`, `seconds`, `/figures`, `/animations`) are left out unless `--all`.
Relative differences are |new − old| / max(|old|, 1e-300), so values near zero (errors of
1e-12 on the gait, say) show large ratios: read them with the values beside them.
"""
import json
import re
import sys

SKIP = ("/timing", "seconds", "/figures", "/animations")


def walk(old, new, path, numbers, other, missing):
    if isinstance(old, dict) and isinstance(new, dict):
        for k in old:
            if k in new:
                walk(old[k], new[k], f"{path}/{k}", numbers, other, missing)
            else:
                missing.append(f"only in the first: {path}/{k}")
        for k in new:
            if k not in old:
                missing.append(f"only in the second: {path}/{k}")
    elif isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            other.append((path, f"{len(old)} entries", f"{len(new)} entries"))
        for i, (a, b) in enumerate(zip(old, new)):
            walk(a, b, f"{path}/{i}", numbers, other, missing)
    elif (
        isinstance(old, (int, float))
        and isinstance(new, (int, float))
        and not isinstance(old, bool)
        and not isinstance(new, bool)
    ):
        rel = abs(new - old) / max(abs(old), 1e-300)
        field = re.sub(r"/\d+(?=/|$)", "/N", path)
        if field not in numbers or rel > numbers[field][0]:
            numbers[field] = (rel, path, old, new)
    elif old != new:
        other.append((path, repr(old)[:60], repr(new)[:60]))


def main(argv):
    import argparse

    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument("old")
    p.add_argument("new")
    p.add_argument("--top", type=int, default=40, help="rows per list (default 40)")
    p.add_argument("--all", action="store_true", help="keep timings, figures, animations")
    a = p.parse_args(argv)
    args, top, keep_all = [a.old, a.new], a.top, a.all
    with open(args[0]) as f:
        old = json.load(f)
    with open(args[1]) as f:
        new = json.load(f)
    numbers, other, missing = {}, [], []
    walk(old, new, "", numbers, other, missing)
    rows = [
        v
        for k, v in numbers.items()
        if keep_all or not any(s in k for s in SKIP)
    ]
    rows.sort(key=lambda r: -r[0])
    changed = [r for r in rows if r[0] > 0]
    print(f"{len(rows)} numeric fields, {len(changed)} differ; largest relative differences:")
    for rel, path, a, b in changed[:top]:
        print(f"  {rel:9.2e}  {path}: {a!r} -> {b!r}")
    kept = [o for o in other if keep_all or not any(s in o[0] for s in SKIP)]
    if kept:
        print(f"{len(kept)} non-numeric differences:")
        for path, a, b in kept[:top]:
            print(f"  {path}: {a} -> {b}")
    for m in missing[:top]:
        print(f"  {m}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
