#!/usr/bin/env python3
"""Work-precision of the peers on the stance phase of the paper's biped, beside stride's.

For the stance of the default gait (from just after touchdown until the takeoff event), the
error of the takeoff state, max |Δ(q, q̇)|, against a tight reference, and the time per
stance, over a range of tolerances, for:
  - SciPy `solve_ivp` DOP853 and Radau (right-hand side lambdified from SymPy, NumPy solve),
  - CasADi CVODES (BDF, the equations as CasADi SX; CasADi's integrator has no events, so it
    is run to the reference's takeoff time, which it is given for free),
  - heyoka's Taylor method (the equations from SymPy via `heyoka.from_sympy`, LLVM-compiled,
    the takeoff as a terminal event),
and stride's own methods from `cargo bench --bench integrate` (its criterion medians in
`target/criterion/work-precision stance to takeoff/` and the errors it writes to
`target/work_precision/stride.json`), all against the same reference state: the script
checks that stride's reference and heyoka's agree before comparing errors.

Optional: needs `pip install scipy sympy casadi heyoka matplotlib` and a release build; not
part of the tests or of any README command. The figure is written to docs/work_precision.svg
and the measured points to target/work_precision/peers.json.

Usage: python3 bench/work_precision.py [--stride target/release/stride] [--quick]
"""
import argparse
import json
import os
import pathlib
import sys
import time

import numpy as np
import sympy as sp

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from scipy_stance import P, stance_equations, stride_json, symbolic_stance  # noqa: E402

TOLERANCES = [1e-6, 1e-8, 1e-10, 1e-12]
OUT = pathlib.Path("target/work_precision")


def timed(run, min_seconds):
    """Median seconds per call over batches of calls lasting at least `min_seconds` in all."""
    run()
    reps, per = 1, []
    t0 = time.perf_counter()
    run()
    one = max(time.perf_counter() - t0, 1e-7)
    reps = max(1, int(0.02 / one))
    spent = 0.0
    while spent < min_seconds or len(per) < 5:
        t0 = time.perf_counter()
        for _ in range(reps):
            run()
        dt = time.perf_counter() - t0
        spent += dt
        per.append(dt / reps)
    return float(np.median(per))


def heyoka_system():
    import heyoka as hy

    q, qd, M, rest = symbolic_stance()
    qdd = M.LUsolve(-rest)
    names = [str(s) for s in q + qd]
    hvars = hy.make_vars(*names)
    subs = dict(zip(q + qd, [sp.Symbol(n) for n in names]))
    rhs = [hy.from_sympy(e.subs(subs)) for e in list(qd) + list(qdd)]
    return list(zip(hvars, rhs)), hvars[2]


def heyoka_run(system, b, y0, tol):
    """A function running heyoka's stance from y0 to the takeoff event at `tol`."""
    import heyoka as hy

    ev = hy.t_event(b - P["b0"], direction=hy.event_direction.positive)
    ta = hy.taylor_adaptive(system, list(y0), tol=tol, t_events=[ev])

    def run():
        ta.time = 0.0
        ta.state[:] = y0
        ta.propagate_until(2.0)
        return ta.state.copy(), ta.time
    return run


def heyoka_curve(system, b, y0, y_ref, min_seconds):
    points = []
    for tol in TOLERANCES:
        run = heyoka_run(system, b, y0, tol)
        y, _ = run()
        points.append(dict(method="heyoka taylor", tol=tol,
                           error=float(np.abs(y - y_ref).max()),
                           seconds=timed(run, min_seconds)))
    return points


def scipy_curves(y0, y_ref, min_seconds):
    from scipy.integrate import solve_ivp

    f_M, f_rest = stance_equations()

    def rhs(_t, y):
        qv, qdv = y[:3], y[3:]
        qdd = np.linalg.solve(np.array(f_M(qv, qdv), float),
                              -np.array(f_rest(qv, qdv), float).ravel())
        return np.concatenate([qdv, qdd])

    def takeoff(_t, y):
        return y[2] - P["b0"]
    takeoff.terminal, takeoff.direction = True, 1.0
    points = []
    for method in ("DOP853", "Radau"):
        for tol in TOLERANCES:
            def run():
                s = solve_ivp(rhs, (0.0, 2.0), y0, method=method, rtol=tol, atol=tol,
                              events=takeoff, first_step=1e-6)
                return s.y_events[0][-1] if s.y_events[0].size else s.y[:, -1]
            y = run()
            points.append(dict(method=f"scipy {method}", tol=tol,
                               error=float(np.abs(y - y_ref).max()),
                               seconds=timed(run, min_seconds)))
    return points


def casadi_curve(y0, t_ref, y_ref, min_seconds):
    import casadi as ca

    q, qd, M, rest = symbolic_stance()
    x = ca.SX.sym("x", 6)
    env = {str(s): x[i] for i, s in enumerate(q + qd)}
    mods = [{"sin": ca.sin, "cos": ca.cos}, "math"]

    def to_sx(e):
        f = sp.lambdify(list(q + qd), e, modules=mods)
        return f(*[env[str(s)] for s in q + qd])
    M_sx = ca.vertcat(*[ca.horzcat(*[to_sx(M[i, j]) for j in range(3)]) for i in range(3)])
    r_sx = ca.vertcat(*[to_sx(rest[i]) for i in range(3)])
    qdd = ca.solve(M_sx, -r_sx)
    dae = {"x": x, "ode": ca.vertcat(x[3:], qdd)}
    points = []
    for tol in TOLERANCES:
        F = ca.integrator("F", "cvodes", dae, 0.0, t_ref,
                          {"abstol": tol, "reltol": tol, "max_num_steps": 100000})

        def run():
            return np.array(F(x0=y0)["xf"]).ravel()
        y = run()
        points.append(dict(method="casadi cvodes (to the known takeoff time)", tol=tol,
                           error=float(np.abs(y - y_ref).max()),
                           seconds=timed(run, min_seconds)))
    return points


def stride_points():
    """stride's points: errors from the bench's JSON, medians from criterion."""
    path = OUT / "stride.json"
    if not path.exists():
        return None, None, []
    data = json.loads(path.read_text())
    crit = pathlib.Path("target/criterion") / "work-precision stance to takeoff"
    points = []
    for row in data["stance"]:
        est = crit / row["id"] / "new" / "estimates.json"
        if not est.exists():
            continue
        median = json.loads(est.read_text())["median"]["point_estimate"] * 1e-9
        points.append(dict(method=f"stride {row['method']}", tol=row["rtol"],
                           error=row["error"], seconds=median))
    return np.array(data["stance_start"]), np.array(data["stance_reference"]), points


def plot(points, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
               "#999999"]
    fig, ax = plt.subplots(figsize=(9.0, 4.6))
    methods = list(dict.fromkeys(p["method"] for p in points))
    for i, m in enumerate(methods):
        ps = sorted((p for p in points if p["method"] == m), key=lambda p: -p["tol"])
        style = "-" if m.startswith("stride") else "--"
        ax.loglog([p["error"] for p in ps], [p["seconds"] * 1e6 for p in ps], style,
                  marker="o", color=colours[i % len(colours)], label=m)
    ax.set_xlabel("error of the takeoff state, max |Δ(q, q̇)|")
    ax.set_ylabel("time per stance, µs (median)")
    ax.set_title("Stance phase of the paper's biped, 3 m/s gait, until takeoff")
    ax.grid(True, which="both", alpha=0.3)
    ax.invert_xaxis()
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path)
    fig.savefig(str(pathlib.Path(path).with_suffix(".png")), dpi=110)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--stride", default="target/release/stride")
    ap.add_argument("--quick", action="store_true", help="shorter timings")
    ap.add_argument("--figure", default="docs/work_precision.svg",
                    help="the figure (SVG; a PNG beside it too)")
    args = ap.parse_args()
    import scipy_stance
    scipy_stance.STRIDE = args.stride
    min_seconds = 0.2 if args.quick else 1.0
    # the SymPy equations every peer integrates, checked against stride's dynamics first
    stance_equations()
    gait = stride_json("gait")["fixed_point"]
    y0 = np.array([gait["q1"], gait["q2"], P["b0"], gait["q1_dot"], gait["q2_dot"],
                   gait["b_dot"]])
    OUT.mkdir(parents=True, exist_ok=True)
    # the reference: heyoka at tol 1e-16, checked against stride's DOP853 at 1e-14
    system, b = heyoka_system()
    y_ref, t_ref = heyoka_run(system, b, y0, 1e-16)()
    stride_start, stride_ref, stride_pts = stride_points()
    if stride_start is not None and np.abs(stride_start - y0).max() > 1e-12:
        sys.exit("stride's bench started from another state: rerun `cargo bench --bench integrate`")
    if stride_ref is not None:
        gap = float(np.abs(stride_ref - y_ref).max())
        print(f"stride's reference against heyoka's: {gap:.2e}")
        if gap > 1e-11:
            sys.exit("the references disagree: the errors would not be comparable")
    else:
        print("no target/work_precision/stride.json: run `cargo bench --bench integrate` first "
              "for stride's curves")
    points = heyoka_curve(system, b, y0, y_ref, min_seconds)
    points += scipy_curves(y0, y_ref, min_seconds)
    try:
        points += casadi_curve(y0, t_ref, y_ref, min_seconds)
    except Exception as e:  # CasADi's plugins are optional
        print(f"CasADi skipped: {e}")
    points += stride_pts
    print(f"{'method':>44} {'tol':>7} {'error':>10} {'µs/stance':>11}")
    for p in points:
        print(f"{p['method']:>44} {p['tol']:>7.0e} {p['error']:>10.2e} {p['seconds'] * 1e6:>11.1f}")
    (OUT / "peers.json").write_text(json.dumps(dict(takeoff_time=t_ref, reference=list(y_ref),
                                                    points=points), indent=1))
    try:
        plot(points, args.figure)
        print(f"figure: {args.figure}")
    except ImportError:
        print("matplotlib missing: no figure")


if __name__ == "__main__":
    main()
