#!/usr/bin/env python3
"""Issue 6: the Fig. 4 closed loop (docs/theory.md section 3 and 6, printed gains) integrated by
CVODES (BDF, Newton) through CasADi and by SciPy's solve_ivp DOP853, at rtol 1e-8,
atol 1e-10 on the 0.01 s output grid of examples/fig4.formation, timing the
integration alone (median of repeated calls, set-up excluded); then the whole
`formation simulate examples/fig4.formation --rtol 1e-8 --atol 1e-10 --format csv
--out /dev/null` process, median of 7 runs.

    pip install -r benches/requirements.txt
    cargo build --release
    python3 benches/compare.py [--formation target/release/formation] [--json out.json]

Equations: (7) tracking errors, (12) and (18) the controller, (20) the centre rate,
(22) the path-parameter rates, (1) the unicycle; world-frame offsets (0, 0), (0, -1),
(0, 1) on the centre path (0.1 s - 3.5, 0.5 cos(0.1 s)).
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time

import numpy as np

K1, K2, GAMMA, EPS = 150.0, 70.0, 1.0, 0.12
OMEGA0, KAPPA1, KAPPA2, KAPPA3 = 5.0, 0.5, 2.0, 0.5
OFFSETS = [0.0, -1.0, 1.0]
STARTS = [(-4.0, 2.0, math.pi / 4), (-3.5, -1.0, math.pi / 4), (-3.5, 0.5, math.pi / 4)]
S_START = 2.0
T_END, STEP, RTOL, ATOL = 30.0, 0.01, 1e-8, 1e-10
GRID = np.array([k * STEP for k in range(int(round(T_END / STEP)))] + [T_END])
Y0 = np.array([v for (x, y, th) in STARTS for v in (x, y, th, S_START)] + [S_START])


def rhs_numpy(t, y):
    """The closed loop, vectorised over the three robots."""
    r = y[:-1].reshape(3, 4)
    x, yy, th, s = r[:, 0], r[:, 1], r[:, 2], r[:, 3]
    s0 = y[-1]
    sn, cs = np.sin(0.1 * s), np.cos(0.1 * s)
    xd, yd = 0.1 * s - 3.5, 0.5 * cs + np.array(OFFSETS)
    xd1, yd1 = 0.1, -0.05 * sn
    xd2, yd2 = 0.0, -0.005 * cs
    sp2 = xd1 * xd1 + yd1 * yd1
    vbar, wbar, thd = np.sqrt(sp2), (xd1 * yd2 - xd2 * yd1) / sp2, np.arctan2(yd1, xd1)
    st, ct = np.sin(th), np.cos(th)
    dx, dy = x - xd, yy - yd
    xe, ye = ct * dx + st * dy, -st * dx + ct * dy
    te = np.arctan2(np.sin(th - thd), np.cos(th - thd))
    q = np.sum(xe * xe + ye * ye + te * te)
    varpi = OMEGA0 * (1 - KAPPA1 * math.exp(-KAPPA2 * t)) * (1 - KAPPA3 * math.tanh(q))
    sinc = np.where(np.abs(te) < 1e-4, 1 - te * te / 6, np.sin(te) / np.where(te == 0, 1, te))
    v = -K1 * xe + vbar * varpi * np.cos(te)
    w = -K2 * te - ye * vbar * varpi * sinc + wbar * varpi
    phi = -vbar * np.cos(te) * xe + ye * vbar * np.sin(te) - te * wbar + GAMMA * (s - s0)
    sdot = -EPS * np.tanh(phi) + varpi
    out = np.empty_like(y)
    out[:-1] = np.stack([v * ct, v * st, w, sdot], axis=1).ravel()
    out[-1] = varpi
    return out


def casadi_rhs(ca):
    t = ca.SX.sym("t")
    y = ca.SX.sym("y", 13)
    s0 = y[12]
    xe_l, ye_l, te_l, parts = [], [], [], []
    for i in range(3):
        x, yy, th, s = y[4 * i], y[4 * i + 1], y[4 * i + 2], y[4 * i + 3]
        xd, yd = 0.1 * s - 3.5, 0.5 * ca.cos(0.1 * s) + OFFSETS[i]
        xd1, yd1 = 0.1, -0.05 * ca.sin(0.1 * s)
        xd2, yd2 = 0.0, -0.005 * ca.cos(0.1 * s)
        sp2 = xd1 * xd1 + yd1 * yd1
        vbar, wbar, thd = ca.sqrt(sp2), (xd1 * yd2 - xd2 * yd1) / sp2, ca.atan2(yd1, xd1)
        dx, dy = x - xd, yy - yd
        xe = ca.cos(th) * dx + ca.sin(th) * dy
        ye = -ca.sin(th) * dx + ca.cos(th) * dy
        te = ca.atan2(ca.sin(th - thd), ca.cos(th - thd))
        xe_l.append(xe), ye_l.append(ye), te_l.append(te)
        parts.append((th, s, vbar, wbar, xe, ye, te))
    q = sum(a * a + b * b + c * c for a, b, c in zip(xe_l, ye_l, te_l))
    varpi = OMEGA0 * (1 - KAPPA1 * ca.exp(-KAPPA2 * t)) * (1 - KAPPA3 * ca.tanh(q))
    rates = []
    for th, s, vbar, wbar, xe, ye, te in parts:
        sinc = ca.if_else(ca.fabs(te) < 1e-4, 1 - te * te / 6, ca.sin(te) / te)
        v = -K1 * xe + vbar * varpi * ca.cos(te)
        w = -K2 * te - ye * vbar * varpi * sinc + wbar * varpi
        phi = -vbar * ca.cos(te) * xe + ye * vbar * ca.sin(te) - te * wbar + GAMMA * (s - s0)
        rates += [v * ca.cos(th), v * ca.sin(th), w, -EPS * ca.tanh(phi) + varpi]
    rates.append(varpi)
    return t, y, ca.vertcat(*rates)


def ye1(y, t):
    """Robot 1's lateral error (7) at state y, time t (for the sanity line)."""
    x, yy, th, s = y[0], y[1], y[2], y[3]
    dx, dy = x - (0.1 * s - 3.5), yy - 0.5 * math.cos(0.1 * s)
    return -math.sin(th) * dx + math.cos(th) * dy


def median_time(f, reps):
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times, out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(root, "target"))
    ap.add_argument("--formation", default=os.path.join(target, "release", "formation"))
    ap.add_argument("--scipy-reps", type=int, default=3)
    ap.add_argument("--json", help="also write the numbers here")
    args = ap.parse_args()
    results = {}

    import casadi as ca

    t, y, f = casadi_rhs(ca)
    dae = {"t": t, "x": y, "ode": f}
    opts = {"abstol": ATOL, "reltol": RTOL, "linear_multistep_method": "bdf",
            "nonlinear_solver_iteration": "newton", "max_num_steps": 1000000}
    t0 = time.perf_counter()
    integ = ca.integrator("F", "cvodes", dae, 0.0, list(GRID), opts)
    setup = time.perf_counter() - t0
    med, times, out = median_time(lambda: integ(x0=Y0), 7)
    xf = np.array(out["xf"])
    stats = integ.stats()
    results["cvodes"] = {"setup_s": setup, "median_s": med, "times_s": times, "ye1_t30": ye1(xf[:, -1], T_END),
                         "samples": xf.shape[1], "steps": stats.get("nsteps"), "rhs": stats.get("nfevals")}
    print(f"CVODES (BDF, Newton) via CasADi {ca.__version__}: integration median {med * 1e3:.2f} ms "
          f"(set-up {setup * 1e3:.1f} ms), {xf.shape[1]} samples, steps {stats.get('nsteps')}, "
          f"rhs {stats.get('nfevals')}, y_e1(30) = {ye1(xf[:, -1], T_END):.6f}")

    from scipy.integrate import solve_ivp
    import scipy

    med, times, sol = median_time(
        lambda: solve_ivp(rhs_numpy, (0.0, T_END), Y0, method="DOP853", t_eval=GRID, rtol=RTOL, atol=ATOL),
        args.scipy_reps)
    results["scipy_dop853"] = {"median_s": med, "times_s": times, "ye1_t30": ye1(sol.y[:, -1], T_END),
                               "samples": sol.y.shape[1], "rhs": int(sol.nfev)}
    print(f"SciPy {scipy.__version__} solve_ivp DOP853: integration median {med:.3f} s, {sol.y.shape[1]} samples, "
          f"rhs {sol.nfev}, y_e1(30) = {ye1(sol.y[:, -1], T_END):.6f}")

    fig4 = os.path.join(root, "examples", "fig4.formation")
    cmd = [args.formation, "simulate", fig4, "--rtol", "1e-8", "--atol", "1e-10", "--format", "csv", "--out", "/dev/null"]
    if not os.path.exists(args.formation):
        sys.exit(f"{args.formation} not found: cargo build --release first, or pass --formation")
    subprocess.run(cmd, check=True, capture_output=True)  # warm the page cache
    def once():
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    med, times, _ = median_time(once, 7)
    results["formation_process"] = {"median_s": med, "times_s": times, "command": " ".join(cmd)}
    print(f"formation simulate (whole process, csv to /dev/null): median of 7 {med * 1e3:.2f} ms")

    # Context: what a process costs before any work, and the run without the CSV.
    context = {
        "spawn_true": ["/bin/true"],
        "formation_version": [args.formation, "--version"],
        "formation_no_csv": cmd[:-4] + ["--output-step", "30", "--format", "csv", "--out", "/dev/null"],
    }
    for name, c in context.items():
        m, ts, _ = median_time(lambda: subprocess.run(c, check=True, stdout=subprocess.DEVNULL,
                                                      stderr=subprocess.DEVNULL), 21)
        results[name] = {"median_s": m, "times_s": ts, "command": " ".join(c)}
        print(f"  context, median of 21: {' '.join(os.path.basename(x) if x == args.formation else x for x in c)}"
              f": {m * 1e3:.2f} ms")

    cv, sp = results["cvodes"]["median_s"], results["scipy_dop853"]["median_s"]
    print(f"ratios: CVODES / formation = {cv / med:.2f} (goal > 1); SciPy DOP853 / formation = {sp / med:.0f} (goal >= 300)")
    results["ratios"] = {"cvodes_over_formation": cv / med, "scipy_over_formation": sp / med}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
