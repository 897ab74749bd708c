#!/usr/bin/env python3
"""scipy's solve_ivp (DOP853) on the closed-loop cases of `cargo bench --bench control`, on this machine.

The issue's yardstick for gimbald's adaptive closed loop: the same system, law and outputs as the
bench's `pd_10s/dopri5_rtol1e-9_1000_samples` (Figure 10 inertia, PD kp = kd = 4 to the setpoint
(1, 0.5) from rest, 10 s, 1,000 outputs) and `pd_sinusoid_100s/dopri5_rtol1e-9_10000_samples` (PD
tracking center 0, amplitude (1, 0.5), 0.1 and 0.05 Hz for 100 s, 10,000 outputs), at rtol = atol =
1e-9. Prints the best wall time over the repeats, the right-hand-side evaluations, and the largest
state error over the outputs against DOP853 at rtol = atol = 1e-13.

Usage: scripts/scipy_pd.py [REPEATS]   (needs numpy and scipy, e.g. in a venv)
"""

import math
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

A, D, JY, KP, KD = 3.0, 1.0, 4.0, 4.0, 4.0
TAU = 2.0 * math.pi


def wrap(e):
    """Into (-pi, pi], as gimbald's shortest_diff."""
    r = e % TAU
    return r - TAU if r > math.pi else r


def setpoint(_t):
    return (1.0, 0.5), (0.0, 0.0)


def sinusoid(t):
    amp, freq = (1.0, 0.5), (0.1, 0.05)
    q, qd = [], []
    for i in range(2):
        w = TAU * freq[i]
        q.append(amp[i] * math.sin(w * t))
        qd.append(amp[i] * w * math.cos(w * t))
    return q, qd


def rhs(reference):
    def f(t, x):
        rq, rv = reference(t)
        u0 = -KP * wrap(x[0] - rq[0]) - KD * (x[2] - rv[0])
        u1 = -KP * wrap(x[1] - rq[1]) - KD * (x[3] - rv[1])
        s, c = math.sin(x[1]), math.cos(x[1])
        a = A + D * c * c
        da = -2.0 * D * s * c
        return [x[2], x[3], (u0 - da * x[2] * x[3]) / a, (u1 + 0.5 * da * x[2] * x[2]) / JY]

    return f


def case(name, reference, t_end, outputs, repeats):
    t_eval = np.linspace(t_end / outputs, t_end, outputs)
    f = rhs(reference)
    args = dict(method="DOP853", t_eval=t_eval)
    truth = solve_ivp(f, (0.0, t_end), [0.0] * 4, rtol=1e-13, atol=1e-13, **args)
    best, sol = math.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        sol = solve_ivp(f, (0.0, t_end), [0.0] * 4, rtol=1e-9, atol=1e-9, **args)
        best = min(best, time.perf_counter() - t0)
    err = float(np.max(np.abs(sol.y - truth.y)))
    print(
        f"{name}: scipy {__import__('scipy').__version__} DOP853 rtol=atol=1e-9, {outputs} outputs: "
        f"best {best * 1e3:.2f} ms over {repeats}, {sol.nfev} evaluations, "
        f"max state error vs rtol=atol=1e-13 {err:.2e}"
    )


def main():
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    case("pd_10s", setpoint, 10.0, 1000, repeats)
    case("pd_sinusoid_100s", sinusoid, 100.0, 10000, max(3, repeats // 4))


if __name__ == "__main__":
    main()
