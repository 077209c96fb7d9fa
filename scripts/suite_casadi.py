#!/usr/bin/env python3
"""CasADi + IPOPT on the problems of `stride suite` (ocp/src/suite/problems.rs), same discretization:
multiple shooting with RK4 (the same substeps), piecewise-constant controls (piecewise-linear where the
Rust problem says so), running costs integrated by the same RK4, bounds at the nodes, the same
starting point. Not part of CI.

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install casadi
    /tmp/venv/bin/python scripts/suite_casadi.py --out out/ipopt.json [--n 100] [--no-sweep] [--only NAME] [--no-expand]
    stride suite --peer out/ipopt.json

Writes a JSON list of records in the format of suite.json's `results` (configuration "ipopt");
`stride suite --peer` recomputes the error to the known optimum from its own table.
"""
import argparse
import json
import math
import time

import casadi as ca

INF = math.inf
EXPAND = True


def ocp(name, nx, nu, f, n, T, x0, *, np=0, substeps=1, running=None, terminal=None,
        xlb=None, xub=None, ulb=None, uub=None, final=None, terminal_eq=None, pwl=False, path=None,
        plb=(), pub=(), pguess=(), xguess=None, uguess=None, terminal_t=None, socs=()):
    """One phase. T is a number (fixed) or (lower, upper, guess) (free). `final` maps state index to
    value; `terminal_eq(x, u, p)` returns the terminal equality residuals; `terminal_t(x, u, T, p)` is
    a terminal cost that reads the duration; each of `socs(x, u, p)` returns `(t, v)` for the
    second-order cone `|v| <= t` at every node (IPOPT has no cones: `|v|² <= t²`, `t >= 0`)."""
    opti = ca.Opti()
    X = opti.variable(nx, n + 1)
    U = opti.variable(nu, n + 1 if pwl else n)
    P = opti.variable(np) if np else ca.MX(0, 1)
    free = isinstance(T, tuple)
    Tv = opti.variable() if free else T
    h = Tv / n / substeps
    J = 0
    for i in range(n):
        x = X[:, i]
        u0, u1 = (U[:, i], U[:, i + 1]) if pwl else (U[:, i], U[:, i])
        q = 0
        for s in range(substeps):
            a, b = s / substeps, (s + 1) / substeps
            ua, um, ub = [u0 + (u1 - u0) * t for t in (a, 0.5 * (a + b), b)]
            k1 = f(x, ua, P)
            k2 = f(x + h / 2 * k1, um, P)
            k3 = f(x + h / 2 * k2, um, P)
            k4 = f(x + h * k3, ub, P)
            if running is not None:
                l1 = running(x, ua, P)
                l2 = running(x + h / 2 * k1, um, P)
                l3 = running(x + h / 2 * k2, um, P)
                l4 = running(x + h * k3, ub, P)
                q += h / 6 * (l1 + 2 * l2 + 2 * l3 + l4)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        J += q
        opti.subject_to(X[:, i + 1] == x)
    opti.subject_to(X[:, 0] == ca.DM(x0))
    uN = U[:, n] if pwl else U[:, n - 1]
    if terminal is not None:
        J += terminal(X[:, n], uN, P)
    if terminal_t is not None:
        J += terminal_t(X[:, n], uN, Tv, P)
    for soc in socs:
        for i in range(n + 1):
            ui = U[:, i] if pwl or i < n else U[:, n - 1]
            t, v = soc(X[:, i], ui, P)
            opti.subject_to(ca.sumsqr(v) <= t ** 2)
            if not isinstance(t, (int, float)):
                opti.subject_to(t >= 0)
    for j in range(nx):
        lo = -INF if xlb is None else xlb[j]
        hi = INF if xub is None else xub[j]
        fixed = final is not None and j in final
        for i in range(1, n + 1):
            # stride lifts a bound at the final node where a terminal equality pins the state to it.
            if i == n and fixed and final[j] in (lo, hi):
                continue
            if lo > -INF:
                opti.subject_to(X[j, i] >= lo)
            if hi < INF:
                opti.subject_to(X[j, i] <= hi)
    for j in range(nu):
        if ulb is not None and ulb[j] > -INF:
            opti.subject_to(U[j, :] >= ulb[j])
        if uub is not None and uub[j] < INF:
            opti.subject_to(U[j, :] <= uub[j])
    if path is not None:
        for i in range(n + 1):
            ui = U[:, i] if pwl or i < n else U[:, n - 1]
            opti.subject_to(path(X[:, i], ui, P) >= 0)
    if final is not None:
        for j, v in final.items():
            opti.subject_to(X[j, n] == v)
    if terminal_eq is not None:
        opti.subject_to(terminal_eq(X[:, n], uN, P) == 0)
    if free:
        lo, hi, guess = T
        opti.subject_to(Tv >= lo)
        if hi < INF:
            opti.subject_to(Tv <= hi)
        opti.set_initial(Tv, guess)
    for j in range(np):
        opti.subject_to(P[j] >= plb[j])
        if pub[j] < INF:
            opti.subject_to(P[j] <= pub[j])
        opti.set_initial(P[j], pguess[j])
    # The Rust suite's guess: x0 clipped into the bounds, or the straight line; zero or given controls.
    for i in range(n + 1):
        for j in range(nx):
            if callable(xguess):
                v = xguess(i)[j]
            elif xguess is not None:
                v = xguess[0][j] + i / n * (xguess[1][j] - xguess[0][j])
            else:
                v = x0[j]
                v = max(v, -INF if xlb is None else xlb[j])
                v = min(v, INF if xub is None else xub[j])
            opti.set_initial(X[j, i], v)
    for i in range(U.shape[1]):
        for j in range(nu):
            v = 0.0 if uguess is None else uguess(i)[j]
            v = max(v, -INF if ulb is None else ulb[j])
            v = min(v, INF if uub is None else uub[j])
            opti.set_initial(U[j, i], v)
    opti.minimize(J)
    # `record_time`: without it (and with `print_time` off) CasADi records no `t_wall_total`, and the
    # clock around `opti.solve()` also counts building the NLP, its derivatives and the solver.
    # `expand`: the MX graph becomes scalar SX functions, CasADi's fast evaluation (3x less time per
    # IPOPT iteration on Van der Pol N = 100), as a CasADi user would set it.
    opti.solver("ipopt", {"print_time": False, "record_time": True, "expand": EXPAND},
                {"print_level": 0, "tol": 1e-10, "max_iter": 3000})
    start = time.perf_counter()
    try:
        sol = opti.solve()
        objective = float(sol.value(J))
    except RuntimeError:
        sol = opti.debug
        objective = float(sol.value(J))
    outer = time.perf_counter() - start
    stats = opti.stats()
    status = "Converged" if stats["return_status"] == "Solve_Succeeded" else stats["return_status"]
    iterations = int(stats["iter_count"])
    # `seconds`: IPOPT's own solve (CasADi's t_wall_total of the solver call: its iterations, linear
    # solves and the function evaluations it calls), comparable to stride's SQP solve without the
    # problem build. `seconds_outer` adds CasADi's setup (the NLP, derivative graphs, solver build).
    seconds = float(stats["t_wall_total"])
    return {"problem": name, "configuration": "ipopt", "status": status,
            "message": stats["return_status"], "iterations": iterations,
            "objective": objective, "optimum": None, "error": 0.0, "tolerance": 0.0,
            "solved": status == "Converged", "seconds": seconds,
            "seconds_proc": float(stats["t_proc_total"]), "seconds_outer": outer,
            "ms_per_iteration": 1e3 * seconds / max(iterations, 1)}


def bryson_denham(n):
    return ocp(f"bryson-denham/N={n}", 2, 1, lambda x, u, p: ca.vertcat(x[1], u[0]), n, 1.0,
               [0.0, 1.0], running=lambda x, u, p: 0.5 * u[0] ** 2, xub=[1 / 9, INF],
               final={0: 0.0, 1: -1.0})


def brachistochrone(n):
    g = 9.81
    f = lambda x, u, p: ca.vertcat(x[2] * ca.sin(u[0]), -x[2] * ca.cos(u[0]), g * ca.cos(u[0]))
    return ocp(f"brachistochrone/N={n}", 3, 1, f, n, (0.01, INF, 1.0), [0, 0, 0], pwl=True,
               running=lambda x, u, p: 1.0, final={0: 1.0, 1: -0.6}, ulb=[0.0], uub=[math.pi],
               xguess=([0, 0, 0], [1.0, -0.6, 1.0]), uguess=lambda i: [1.0])


def zermelo(n):
    f = lambda x, u, p: ca.vertcat(ca.cos(u[0]) + 0.5, ca.sin(u[0]))
    return ocp(f"zermelo/N={n}", 2, 1, f, n, (0.01, INF, 2.0), [0, 0], running=lambda x, u, p: 1.0,
               final={0: 1.0, 1: 1.0}, xguess=([0, 0], [1, 1]), uguess=lambda i: [0.5])


def moon_lander(n):
    return ocp(f"moon-lander/N={n}", 2, 1, lambda x, u, p: ca.vertcat(x[1], u[0] - 1.5), n,
               (0.1, INF, 4.0), [10.0, -2.0], running=lambda x, u, p: u[0], xlb=[0.0, -INF],
               ulb=[0.0], uub=[3.0], final={0: 0.0, 1: 0.0}, xguess=([10, -2], [0, 0]),
               uguess=lambda i: [1.5])


def hypersensitive(n):
    return ocp(f"hypersensitive/N={n}", 1, 1, lambda x, u, p: u[0] - x[0] ** 3, n, 20.0, [1.0],
               substeps=2, pwl=True, running=lambda x, u, p: 0.5 * x[0] ** 2 + 0.5 * u[0] ** 2,
               final={0: 1.5})


def orbit_raising(n):
    thrust, rate = 0.1405, 0.0749

    def f(x, u, p):
        r, vr, vt, m = x[0], x[2], x[3], x[4]
        return ca.vertcat(vr, vt / r, vt * vt / r - 1 / r ** 2 + thrust * ca.sin(u[0]) / m,
                          -vr * vt / r + thrust * ca.cos(u[0]) / m, -rate)
    return ocp(f"orbit-raising/N={n}", 5, 1, f, n, 3.32, [1, 0, 0, 1, 1], substeps=2,
               terminal=lambda x, u, p: -x[0],
               terminal_eq=lambda x, u, p: ca.vertcat(x[2], x[3] - 1 / ca.sqrt(x[0])),
               xlb=[0.5, -INF, -INF, -INF, -INF], uguess=lambda i: [0.5 if i < n // 2 else 2.5])


def min_time_parameter(n):
    return ocp(f"min-time-parameter/N={n}", 2, 1, lambda x, u, p: ca.vertcat(p[0] * x[1], p[0] * u[0]),
               n, 1.0, [0, 0], np=1, terminal=lambda x, u, p: p[0], ulb=[-1.0], uub=[1.0],
               final={0: 1.0, 1: 0.0}, plb=[0.1], pub=[INF], pguess=[3.0],
               xguess=([0, 0], [1, 0]), uguess=lambda i: [0.0])


def van_der_pol(n):
    f = lambda x, u, p: ca.vertcat((1 - x[1] ** 2) * x[0] - x[1] + u[0], x[0])
    return ocp(f"van-der-pol/N={n}", 2, 1, f, n, 10.0, [0.0, 1.0],
               running=lambda x, u, p: x[0] ** 2 + x[1] ** 2 + u[0] ** 2, xlb=[-0.25, -INF],
               ulb=[-1.0], uub=[1.0])


def cart_pole(n):
    mc, mp, l, g = 1.0, 0.3, 0.5, 9.81

    def f(x, u, p):
        s, c = ca.sin(x[1]), ca.cos(x[1])
        w2 = x[3] ** 2
        den = mc + mp * s * s
        return ca.vertcat(x[2], x[3], (u[0] + mp * s * (l * w2 + g * c)) / den,
                          -(u[0] * c + mp * l * w2 * c * s + (mc + mp) * g * s) / (l * den))
    return ocp(f"cart-pole/N={n}", 4, 1, f, n, 2.5, [0, 0, 0, 0], substeps=2,
               running=lambda x, u, p: u[0] ** 2, xlb=[-1, -INF, -INF, -INF],
               xub=[1, INF, INF, INF], ulb=[-15.0], uub=[15.0],
               final={0: 0.0, 1: math.pi, 2: 0.0, 3: 0.0})


def alp_rider(n):
    def f(y, u, p):
        return ca.vertcat(-10 * y[0] + u[0] + u[1], -2 * y[1] + u[0] + 2 * u[1],
                          -3 * y[2] + 5 * y[3] + u[0] - u[1], 5 * y[2] - 3 * y[3] + u[0] + 3 * u[1], 1)
    # The path constraint at every node but the pinned first one (x0 is fixed there), as stride does
    # for bounds; stride applies path constraints at every node 0..=N, so include node 0 too.
    r = ocp(f"alp-rider/N={n}", 5, 2, f, n, 20.0, [2, 1, 2, 1, 0], substeps=2,
            running=lambda y, u, p: 100 * (y[0] ** 2 + y[1] ** 2 + y[2] ** 2 + y[3] ** 2)
            + 0.01 * (u[0] ** 2 + u[1] ** 2),
            final={0: 2.0, 1: 3.0, 2: 1.0, 3: -2.0, 4: 20.0},
            path=lambda y, u, p: y[0] ** 2 + y[1] ** 2 + y[2] ** 2 + y[3] ** 2
            - sum(w * ca.exp(-b * (y[4] - a) ** 2) for a, b, w in
                  ((3, 12, 3), (6, 10, 3), (10, 6, 3), (15, 4, 8))) - 0.01,
            xguess=([2, 1, 2, 1, 0], [2, 3, 1, -2, 20]), uguess=lambda i: [0.0, 0.0])
    return r


def quadrotor(n):
    g, hover = 9.81, 9.81 / 2

    def f(x, u, p):
        F = u[0] + u[1]
        return ca.vertcat(x[3], x[4], x[5], -F * ca.sin(x[2]), F * ca.cos(x[2]) - g,
                          (u[1] - u[0]) * 0.2 / 0.05)
    return ocp(f"quadrotor/N={n}", 6, 2, f, n, 2.0, [0] * 6, substeps=2,
               running=lambda x, u, p: (u[0] - hover) ** 2 + (u[1] - hover) ** 2,
               ulb=[0, 0], uub=[10, 10], xlb=[-INF, -INF, -1, -INF, -INF, -INF],
               xub=[INF, INF, 1, INF, INF, INF], final={0: 1.0, 1: 1.0, 2: 0, 3: 0, 4: 0, 5: 0},
               xguess=([0] * 6, [1, 1, 0, 0, 0, 0]), uguess=lambda i: [hover, hover])


def acrobot(n):
    def f(q, u, p):
        s1, s2, c2, s12 = ca.sin(q[0]), ca.sin(q[1]), ca.cos(q[1]), ca.sin(q[0] + q[1])
        i1 = i2 = 1 / 3
        lc, g = 0.5, 9.81
        m11, m12, m22 = i1 + i2 + 1 + 2 * lc * c2, i2 + lc * c2, i2
        h1 = -lc * s2 * q[3] * (2 * q[2] + q[3])
        h2 = lc * s2 * q[2] ** 2
        t1 = -lc * g * s1 - g * (s1 + lc * s12) - h1
        t2 = -lc * g * s12 + u[0] - h2
        det = m11 * m22 - m12 ** 2
        return ca.vertcat(q[2], q[3], (m22 * t1 - m12 * t2) / det, (m11 * t2 - m12 * t1) / det)
    return ocp(f"acrobot/N={n}", 4, 1, f, n, 4.0, [0] * 4, substeps=2,
               running=lambda x, u, p: u[0] ** 2, ulb=[-10.0], uub=[10.0],
               final={0: math.pi, 1: 0, 2: 0, 3: 0}, xguess=([0] * 4, [math.pi, 0, 0, 0]),
               uguess=lambda i: [0.0])


def hang_glider(n):
    v0, w0 = 13.2275675, -1.28750052

    def f(x, u, p):
        a = (x[0] / 100 - 2.5) ** 2
        vy = x[3] - 2.5 * (1 - a) * ca.exp(-a)
        w = 0.5 * 1.13 * 14 / 100 * ca.sqrt(x[2] ** 2 + vy ** 2)
        cd = 0.034 + 0.069662 * u[0] ** 2
        return ca.vertcat(x[2], x[3], -w * (u[0] * vy + cd * x[2]), w * (u[0] * x[2] - cd * vy) - 9.80665)
    return ocp(f"hang-glider/N={n}", 4, 1, f, n, (1.0, INF, 100.0), [0, 1000, v0, w0],
               terminal=lambda x, u, p: -x[0], xlb=[0, -INF, 0, -INF], ulb=[0.0], uub=[1.4],
               final={1: 900.0, 2: v0, 3: w0}, xguess=([0, 1000, v0, w0], [1250, 900, v0, w0]),
               uguess=lambda i: [0.7])


def shuttle_reentry(n):
    deg = math.pi / 180

    def f(x, u, p):
        h, lat, v, gamma, psi = x[0], x[2], x[3], x[4], x[5]
        r = h + 20902900.0
        g = 0.14076539e17 / r ** 2
        rho = 0.002378 * ca.exp(-h / 23800.0)
        a = u[0] * 180 / math.pi
        cl = -0.20704 + 0.029244 * a
        cd = 0.07854 - 0.61592e-2 * a + 0.621408e-3 * a ** 2
        q = 0.5 * 2690 * 32.174 / 203000 * rho * v ** 2
        return ca.vertcat(v * ca.sin(gamma),
                          v * ca.cos(gamma) * ca.sin(psi) / (r * ca.cos(lat)),
                          v * ca.cos(gamma) * ca.cos(psi) / r,
                          -q * cd - g * ca.sin(gamma),
                          q * cl * ca.cos(u[1]) / v + ca.cos(gamma) * (v / r - g / v),
                          q * cl * ca.sin(u[1]) / (v * ca.cos(gamma))
                          + v * ca.cos(gamma) * ca.sin(psi) * ca.sin(lat) / (r * ca.cos(lat)))
    start = [260000.0, 0, 0, 25600.0, -deg, 90 * deg]
    end = [80000.0, 80 * deg, 35 * deg, 2500.0, -5 * deg, 10 * deg]
    return ocp(f"shuttle-reentry/N={n}", 6, 2, f, n, (1000.0, 4000.0, 2000.0), start,
               terminal=lambda x, u, p: -x[2] * 180 / math.pi,
               xlb=[0, -INF, -89 * deg, 1.0, -89 * deg, -math.pi],
               xub=[INF, INF, 89 * deg, INF, 89 * deg, math.pi],
               ulb=[-90 * deg, -89 * deg], uub=[90 * deg, deg],
               final={0: 80000.0, 3: 2500.0, 4: -5 * deg}, xguess=(start, end),
               uguess=lambda i: [17 * deg, -75 * deg])


def car_obstacles(n):
    f = lambda x, u, p: ca.vertcat(x[2], x[3], u[0], u[1])
    # The Rust guess: the straight line at rest with y = -0.8 sin(2 pi s).
    line = [[10 * i / n, -0.8 * math.sin(2 * math.pi * i / n), 0.0, 0.0] for i in range(n + 1)]
    return ocp(f"car-obstacles/N={n}", 4, 2, f, n, (0.5, INF, 8.0), [0, 0, 0, 0],
               terminal_t=lambda x, u, T, p: T,
               socs=[lambda x, u, p: (2.0, x[2:4]), lambda x, u, p: (1.0, u[0:2])],
               path=lambda x, u, p: ca.vertcat((x[0] - 3) ** 2 + (x[1] - 0.2) ** 2 - 1,
                                               (x[0] - 7) ** 2 + (x[1] + 0.3) ** 2 - 1),
               final={0: 10.0, 1: 0.0, 2: 0.0, 3: 0.0}, xguess=lambda i: line[i], uguess=lambda i: [0.0, 0.0])


def chain_of_masses(n):
    masses, rest, stiffness, mass = 4, 0.033, 1.0, 0.03
    nf = masses - 2
    nx = 6 * nf + 3

    def line(end):
        x = [0.0] * nx
        for j in range(1, nf + 1):
            for k in range(3):
                x[3 * (j - 1) + k] = end[k] * j / (nf + 1)
        x[6 * nf:6 * nf + 3] = end
        return x

    def f(x, u, p):
        def pos(j):
            if j == 0:
                return ca.DM.zeros(3)
            return x[3 * (j - 1):3 * j] if j <= nf else x[6 * nf:6 * nf + 3]

        def link(j):
            d = pos(j + 1) - pos(j)
            return stiffness * (1 - rest / ca.norm_2(d)) * d
        dx = []
        for j in range(1, nf + 1):
            dx.append(x[3 * nf + 3 * (j - 1):3 * nf + 3 * j])
        for j in range(1, nf + 1):
            dx.append((link(j) - link(j - 1)) / mass + ca.DM([0, 0, -9.81]))
        dx.append(u[0:3])
        return ca.vertcat(*dx)
    ref = ca.DM(line([1.0, 0.0, 0.0]))
    x0 = line([0.8, 0.4, -0.3])
    ylb = [-INF] * nx
    for j in range(nf):
        ylb[3 * j + 1] = -0.1
    ylb[6 * nf + 1] = -0.1
    return ocp(f"chain-of-masses/N={n}", nx, 3, f, n, 10.0, x0, substeps=2,
               running=lambda x, u, p: 25 * ca.sumsqr(x - ref) + ca.sumsqr(u),
               terminal=lambda x, u, p: 25 * ca.sumsqr(x - ref),
               path=lambda x, u, p: ca.vertcat(*[x[i] + 0.1 for i in range(nx) if ylb[i] == -0.1]),
               ulb=[-1.0] * 3, uub=[1.0] * 3)


def two_phases(n):
    """Bryson-Denham in two linked phases: the same discrete problem as bryson_denham(n)."""
    r = bryson_denham(n)
    r["problem"] = f"bryson-denham-2-phases/N={n}"
    return r


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--no-sweep", action="store_true")
    ap.add_argument("--out", default="out/ipopt.json")
    ap.add_argument("--only", default="", help="only the problems whose name contains this")
    ap.add_argument("--no-expand", action="store_true",
                    help="evaluate CasADi's MX graphs as they are (slower; the records before this option)")
    a = ap.parse_args()
    global EXPAND
    EXPAND = not a.no_expand
    n = a.n
    jobs = [(van_der_pol, n), (bryson_denham, n), (hypersensitive, max(n, 100)), (zermelo, n),
            (brachistochrone, n), (moon_lander, n), (orbit_raising, n), (cart_pole, n),
            (min_time_parameter, n), (two_phases, n), (alp_rider, n), (quadrotor, n), (acrobot, n),
            (hang_glider, n), (shuttle_reentry, n), (car_obstacles, n), (chain_of_masses, n)]
    if not a.no_sweep:
        for m in (50, 200, 500, 1000):
            jobs += [(bryson_denham, m)] if m != n else []
            jobs += [(hypersensitive, m)] if m >= 100 and m != max(n, 100) else []
    out = []
    for job, m in jobs:
        if a.only and a.only not in job.__name__.replace("_", "-"):
            continue
        r = job(m)
        print(f"{r['problem']:<32} {r['status']:<16} {r['iterations']:>4} its  J {r['objective']:>16.10f}"
              f"  {r['seconds'] * 1e3:>8.1f} ms ({r['ms_per_iteration']:.2f} ms/it; with CasADi's setup"
              f" {r['seconds_outer'] * 1e3:.1f} ms)", flush=True)
        out.append(r)
    with open(a.out, "w") as fh:
        json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
