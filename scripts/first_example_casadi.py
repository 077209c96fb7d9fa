#!/usr/bin/env python3
"""The README's first example (examples/double_integrator.rs) in CasADi + IPOPT, written as a CasADi
user writes it (Opti stack, RK4 multiple shooting by hand): the lines-of-code comparison's peer."""
import casadi as ca

N, T = 20, 2.0
opti = ca.Opti()
X, U = opti.variable(2, N + 1), opti.variable(1, N)
f = lambda x, u: ca.vertcat(x[1], u)
h, J = T / N, 0
for k in range(N):
    x, u = X[:, k], U[:, k]
    k1 = f(x, u)
    k2 = f(x + h / 2 * k1, u)
    k3 = f(x + h / 2 * k2, u)
    k4 = f(x + h * k3, u)
    opti.subject_to(X[:, k + 1] == x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    J += h * u ** 2  # u is constant over the interval
opti.subject_to(X[:, 0] == ca.DM([0, 0]))
opti.subject_to(X[:, N] == ca.DM([1, 0]))
opti.subject_to(opti.bounded(-2, U, 2))
opti.minimize(J)
opti.solver("ipopt")
sol = opti.solve()
print(opti.stats()["return_status"], "cost", sol.value(J))
