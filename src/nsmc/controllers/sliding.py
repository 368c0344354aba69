"""The paper's sliding surface and equivalent control, compiled, for every SMC law.

S = G E with E = X_d - X = [e; e'] and G = [G_p G_v] (G_v diagonal, positive); the
equivalent control along the surface U_eq = M_hat (q_d'' + G_v^-1 G_p e') + h_hat (15)
from a nominal model's M_hat(q) and h_hat(q, q'). G lies in the compiled parameter
vector p from offset g0, row-major; results go to the diagnostics vector's S and U_eq
slots (nsmc.controllers.base).
"""

from __future__ import annotations

from ..compiled import kernel


@kernel
def surface_into(p, g0, m, q, dq, qd, dqd, diag):
    """S = G E into diag[0:m] and G into the diagnostics' G slot; G at p[g0:]."""
    n = 2 * m
    for j in range(m):
        S = 0.0
        for i in range(m):
            S += p[g0 + j * n + i] * (qd[i] - q[i]) + p[g0 + j * n + m + i] * (dqd[i] - dq[i])
        diag[j] = S
    for i in range(m * n):
        diag[3 * m + i] = p[g0 + i]



@kernel
def equivalent_control_into(p, g0, m, dq, dqd, ddqd, M_hat, h_hat, diag):
    """U_eq = M_hat (q_d'' + G_v^-1 G_p e') + h_hat into diag[m:2m] (G at p[g0:], G_v
    diagonal); the U_c slot diag[2m:3m] is used as scratch."""
    n = 2 * m
    for j in range(m):
        Gpe = 0.0
        for i in range(m):
            Gpe += p[g0 + j * n + i] * (dqd[i] - dq[i])
        diag[2 * m + j] = ddqd[j] + Gpe / p[g0 + j * n + m + j]
    for i in range(m):
        u = h_hat[i]
        for j in range(m):
            u += M_hat[i, j] * diag[2 * m + j]
        diag[m + i] = u
