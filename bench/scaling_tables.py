#!/usr/bin/env python3
"""The tables of docs/performance.md "How codegen scales", from the runs that measure them:

  STRIDE_CHAIN_SIZES=2,4,6,8,10,12,16,20,24,30 STRIDE_SCALING_CSV=scaling.csv \\
      cargo bench -p stride-codegen --bench scaling          # codegen time, operations
  cargo bench --manifest-path bench/scaling/Cargo.toml --bench eval   # criterion medians
  python3 bench/pinocchio_chain.py --csv pinocchio.csv       # optional peer
  python3 bench/scaling_tables.py scaling.csv target/criterion [pinocchio.csv]

The criterion medians are read from <criterion dir>/*/new/estimates.json ("median").
"""
import csv
import glob
import json
import os
import sys


def fmt_ns(ns):
    if ns is None:
        return ""
    return f"{ns:.0f} ns" if ns < 1000 else f"{ns / 1000:.2f} µs"


def medians(criterion_dir):
    out = {}
    for bench in glob.glob(os.path.join(criterion_dir, "*", "new", "benchmark.json")):
        with open(bench) as f:
            full_id = json.load(f)["full_id"]
        with open(os.path.join(os.path.dirname(bench), "estimates.json")) as f:
            out[full_id] = json.load(f)["median"]["point_estimate"]
    return out


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    rows = list(csv.DictReader(open(sys.argv[1])))
    med = medians(sys.argv[2])
    peer = {}
    if len(sys.argv) > 3:
        for r in csv.DictReader(open(sys.argv[3])):
            peer[(r["family"], int(r["n"]), r["algorithm"])] = float(r["cpp_ns"])
    for family in ["chain", "tree"]:
        fam = [r for r in rows if r["family"] == family]
        if not fam:
            continue
        print(f"\n{family}:\n")
        print("| n | backend | codegen s | ops dynamics | ops derivatives | ops impact | source kB | dynamics | derivatives |")
        print("|---|---|---|---|---|---|---|---|---|")
        for r in sorted(fam, key=lambda r: (int(r["n"]), r["backend"])):
            n, b = int(r["n"]), r["backend"]
            d = med.get(f"{family}{n} {b}: dynamics")
            dd = med.get(f"{family}{n} {b}: derivatives")
            impact = f"{int(r['ops_impact']):,}" if family == "chain" else ""
            print(f"| {n} | {b} | {float(r['codegen_s']):.2f} | {int(r['ops_dynamics']):,} | {int(r['ops_derivatives']):,} | {impact} | {float(r['source_kb']):,.0f} | {fmt_ns(d)} | {fmt_ns(dd)} |".replace(",", " "))
    if peer:
        print("\nstride (recursive) against Pinocchio (C++ estimate):\n")
        print("| model | n | stride dynamics (M, h, G, B) | Pinocchio crba + coriolis + gravity | Pinocchio rnea | stride derivatives | Pinocchio rnea derivatives |")
        print("|---|---|---|---|---|---|---|")
        for (family, n, alg) in sorted(k for k in peer if k[2] == "crba"):
            s = med.get(f"{family}{n} recursive: dynamics")
            sd = med.get(f"{family}{n} recursive: derivatives")
            print(f"| {family} | {n} | {fmt_ns(s)} | {fmt_ns(peer.get((family, n, 'M+C+G')))} | {fmt_ns(peer.get((family, n, 'rnea')))} | {fmt_ns(sd)} | {fmt_ns(peer.get((family, n, 'rnea_derivs')))} |")


if __name__ == "__main__":
    main()
