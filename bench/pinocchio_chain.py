#!/usr/bin/env python3
"""The peer of the scaling benchmark: the same planar chains and branched trees as
`stride_codegen::chain` (n revolute links of length l = 0.5 m, each a body of mass 1 kg, centre
at l/2, inertia 0.02 kg m^2 about it, gravity 9.81 m/s^2 along -y), built in Pinocchio, and the
time per call of its algorithms:

  crba            M(q)                                  (composite rigid body)
  rnea            h(q, qd) qd + G(q)                    (recursive Newton-Euler, a = 0)
  coriolis        the Coriolis matrix C(q, qd)          (computeCoriolisMatrix)
  gravity         G(q)                                  (computeGeneralizedGravity)
  M+C+G           crba + coriolis + gravity             (what stride's `dynamics` returns)
  rnea_derivs     d(tau)/dq, d(tau)/dqd, M              (computeRNEADerivatives)

Each is timed from Python (timeit, median of repeats); the Python call overhead is the median
time of a call through the same binding layer that does no dynamics, `pin.normalize(model, q)`
(a model and a numpy vector in, the vector converted to Eigen and back; for revolute joints it
changes nothing), and is subtracted once per binding call, to estimate the C++ time. That
overhead is a lower bound of the real one (crba also passes `data` and returns an n x n array),
so the C++ estimates err on the slow side. Optional: it needs
`pip install pin`; it is never run by the tests.

  python3 bench/pinocchio_chain.py                      # n = 2,4,8,12,16,24,30
  python3 bench/pinocchio_chain.py --sizes 12,24 --csv pinocchio.csv
"""
import argparse
import statistics
import sys
import timeit

try:
    import numpy as np
    import pinocchio as pin
except ImportError as e:  # pragma: no cover
    sys.exit(f"bench/pinocchio_chain.py needs numpy and Pinocchio (pip install pin): {e}")

L, M, I, G = 0.5, 1.0, 0.02, 9.81


def planar_model(n, family):
    """n links hinged about z; link i hangs from link i-1 (chain) or link i//2 (tree)."""
    model = pin.Model()
    model.gravity.linear = np.array([0.0, -G, 0.0])
    joint_ids = {0: 0}
    for i in range(1, n + 1):
        if family == "chain":
            parent = i - 1
            at = 0.0 if i == 1 else L
        else:
            parent = 0 if i == 1 else i // 2
            at = 0.0 if i == 1 else (L if i % 2 == 1 else L / 2)
        placement = pin.SE3(np.eye(3), np.array([at, 0.0, 0.0]))
        jid = model.addJoint(joint_ids[parent], pin.JointModelRZ(), placement, f"joint{i}")
        inertia = pin.Inertia(M, np.array([L / 2, 0.0, 0.0]), np.diag([I, I, I]))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        joint_ids[i] = jid
    return model


def per_call(fn, number, repeat):
    """Median seconds per call of fn over `repeat` runs of `number` calls."""
    runs = timeit.repeat(fn, number=number, repeat=repeat)
    return statistics.median(runs) / number


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="2,4,8,12,16,24,30")
    ap.add_argument("--families", default="chain,tree")
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--csv", help="also write the rows to this CSV file")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    rows = []
    print(f"pinocchio {pin.__version__}; times in ns per call (median of {args.repeat} runs)")
    print(f"{'family':<6} {'n':>3} {'algorithm':<12} {'python':>9} {'overhead':>9} {'c++':>9}")
    for family in args.families.split(","):
        for n in sizes:
            model = planar_model(n, family)
            data = model.createData()
            rng = np.random.default_rng(n)
            q = rng.uniform(-1, 1, model.nq)
            v = rng.uniform(-1, 1, model.nv)
            a = np.zeros(model.nv)
            number = max(2000, 200000 // (n * n))
            calls = {
                "crba": lambda: pin.crba(model, data, q),
                "rnea": lambda: pin.rnea(model, data, q, v, a),
                "coriolis": lambda: pin.computeCoriolisMatrix(model, data, q, v),
                "gravity": lambda: pin.computeGeneralizedGravity(model, data, q),
                "M+C+G": lambda: (
                    pin.crba(model, data, q),
                    pin.computeCoriolisMatrix(model, data, q, v),
                    pin.computeGeneralizedGravity(model, data, q),
                ),
                "rnea_derivs": lambda: pin.computeRNEADerivatives(model, data, q, v, a),
            }
            overhead = per_call(lambda: pin.normalize(model, q), number, args.repeat)
            for name, fn in calls.items():
                t = per_call(fn, number, args.repeat)
                k = 3 if name == "M+C+G" else 1
                cpp = t - k * overhead
                rows.append((family, n, name, t * 1e9, k * overhead * 1e9, cpp * 1e9))
                print(f"{family:<6} {n:>3} {name:<12} {t*1e9:>9.1f} {k*overhead*1e9:>9.1f} {cpp*1e9:>9.1f}")
    if args.csv:
        with open(args.csv, "w") as f:
            f.write("family,n,algorithm,python_ns,overhead_ns,cpp_ns\n")
            for r in rows:
                f.write("{},{},{},{:.1f},{:.1f},{:.1f}\n".format(*r))
        print(f"wrote {args.csv}")


if __name__ == "__main__":
    main()
