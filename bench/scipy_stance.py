#!/usr/bin/env python3
"""SciPy's DOP853 and Radau on the stance phase of the paper's biped, for comparison with
stride's work-precision benchmark (`cargo bench --bench integrate`, "stance to takeoff").

Optional: needs `pip install scipy sympy` and a built `stride` binary (it asks
`stride gait --json` for the default gait and `stride dynamics --json` to check its own
equations). Not part of the tests or of any README command.

The stance dynamics are derived here with SymPy from the model's geometry
(model/telescopic_biped.toml, [phases.stance]: ankle pinned at the origin, hip at
(a + b)(cos q1, sin q1), thigh masses a/2 from the hip along each leg, the swing leg at
angle q1 + q2, spring k (b - b0)^2 / 2), lambdified with NumPy, and compared with stride's
generated M, h, G at a state before any timing: the script stops if they disagree.

Usage: python3 bench/scipy_stance.py [path/to/stride]
"""
import json
import subprocess
import sys
import time

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

STRIDE = sys.argv[1] if len(sys.argv) > 1 else "target/release/stride"
P = dict(m_h=10.0, m=5.0, k=1000.0, b0=0.8, a=0.5, g=9.8)


def stride_json(*args):
    return json.loads(subprocess.run([STRIDE, *args, "--json"], check=True,
                                     capture_output=True, text=True).stdout)


def symbolic_stance():
    """q, q̇ symbols, M and the rest M q̈ + rest = 0 of the stance, as SymPy expressions."""
    q1, q2, b = sp.symbols("q1 q2 b")
    d1, d2, db = sp.symbols("d1 d2 db")
    q, qd = [q1, q2, b], [d1, d2, db]
    a, b0, m_h, m, k, g = (P[n] for n in ("a", "b0", "m_h", "m", "k", "g"))
    e1 = sp.Matrix([sp.cos(q1), sp.sin(q1)])
    e2 = sp.Matrix([sp.cos(q1 + q2), sp.sin(q1 + q2)])
    hip = (a + b) * e1
    masses = [(m_h, hip), (m, hip - a / 2 * e1), (m, hip - a / 2 * e2)]
    qv, qdv = sp.Matrix(q), sp.Matrix(qd)
    T = sum(mi * (p.jacobian(qv) * qdv).dot(p.jacobian(qv) * qdv) / 2 for mi, p in masses)
    V = sum(mi * g * p[1] for mi, p in masses) + k * (b - b0) ** 2 / 2
    M = sp.hessian(T, qdv).applyfunc(sp.simplify)
    G = sp.Matrix([sp.diff(V, x) for x in q])
    # Lagrange: M q'' + (dM/dt q' - dT/dq) + G = 0 (stride's h q' + G)
    m_dot = sp.Matrix(3, 3, lambda i, j: sum(sp.diff(M[i, j], x) * v for x, v in zip(q, qd)))
    rest = (m_dot * qdv - sp.Matrix([sp.diff(T, x) for x in q]) + G).applyfunc(sp.expand)
    return q, qd, M, rest


def stance_equations():
    """M(q, q̇) and the rest, lambdified with NumPy, checked against stride's dynamics."""
    q, qd, M, rest = symbolic_stance()
    f_M = sp.lambdify([q, qd], M, "numpy")
    f_rest = sp.lambdify([q, qd], rest, "numpy")
    check_against_stride(f_M, f_rest)
    return f_M, f_rest


def check_against_stride(f_M, f_rest):
    """Stops the script if the SymPy equations differ from `stride dynamics --json` at a state."""
    qs, qds = [1.2, 0.6, 0.78], [-2.0, 1.5, -0.3]
    d = stride_json("dynamics", "--phase", "stance", "--q", "1.2,0.6,0.78", "--qd", "-2.0,1.5,-0.3")
    M_s, h_s, G_s = np.array(d["M"]), np.array(d["h"]), np.array(d["G"])
    err = max(np.abs(np.array(f_M(qs, qds), float) - M_s).max(),
              np.abs(np.array(f_rest(qs, qds), float).ravel() - (h_s @ qds + G_s)).max())
    if err > 1e-10:
        sys.exit(f"the SymPy stance equations disagree with stride's by {err:e}")


def main():
    f_M, f_rest = stance_equations()
    gait = stride_json("gait")["fixed_point"]
    y0 = [gait["q1"], gait["q2"], P["b0"], gait["q1_dot"], gait["q2_dot"], gait["b_dot"]]

    def rhs(_t, y):
        qv, qdv = y[:3], y[3:]
        qdd = np.linalg.solve(np.array(f_M(qv, qdv), float),
                              -np.array(f_rest(qv, qdv), float).ravel())
        return np.concatenate([qdv, qdd])

    def takeoff(_t, y):
        return y[2] - P["b0"]
    takeoff.terminal, takeoff.direction = True, 1.0

    def run(method, rtol):
        # start just past touchdown, where the guard is exactly zero
        return solve_ivp(rhs, (0.0, 2.0), y0, method=method, rtol=rtol, atol=rtol,
                         events=takeoff, first_step=1e-6)

    ref = run("DOP853", 1e-13)
    y_ref = ref.y_events[0][-1] if ref.y_events[0].size else ref.y[:, -1]
    print(f"stance from the {P['b0']} m touchdown of the default gait; error: max |Δ(q, q̇)| "
          "at takeoff against SciPy DOP853 at rtol 1e-13")
    print(f"{'method':>8} {'rtol':>7} {'error':>10} {'evals':>7} {'ms/stance':>10}")
    for method in ("DOP853", "Radau"):
        for rtol in (1e-6, 1e-8, 1e-10):
            s = run(method, rtol)
            y_to = s.y_events[0][-1] if s.y_events[0].size else s.y[:, -1]
            reps = 3
            t0 = time.perf_counter()
            for _ in range(reps):
                run(method, rtol)
            ms = (time.perf_counter() - t0) / reps * 1e3
            print(f"{method:>8} {rtol:>7.0e} {np.abs(y_to - y_ref).max():>10.2e} "
                  f"{s.nfev:>7} {ms:>10.1f}")


if __name__ == "__main__":
    main()
