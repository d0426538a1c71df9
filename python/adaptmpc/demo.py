"""A short demonstration of the core: iLQR model-predictive control of a
3-D point mass with torque limits, reaching a target under the paper's
end-effector cost. It prints the cost per solver iteration of the first plan
and the distance to the target along the closed-loop run."""

from __future__ import annotations

import time

import numpy as np

from adaptmpc.core import ILQR, EndEffectorCost


def point_mass_dynamics(dt: float, mass: float, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """x = [p (3), v (3)], u = force (3), semi-implicit Euler, as (F, f) stacks."""
    A = np.eye(6)
    A[:3, 3:] = dt * np.eye(3)
    B = np.zeros((6, 3))
    B[3:] = dt / mass * np.eye(3)
    B[:3] = dt * dt / mass * np.eye(3)
    F = np.repeat(np.hstack([A, B])[None], horizon, axis=0)
    return F, np.zeros((horizon, 6))


def run_core_demo(steps: int = 60, horizon: int = 15, seed: int = 0) -> float:
    """Runs the demo and returns the final distance to the target (metres)."""
    rng = np.random.default_rng(seed)
    dt, mass, limit = 0.05, 1.0, 2.0
    F, f = point_mass_dynamics(dt, mass, horizon)
    target = rng.uniform(-0.3, 0.3, size=3)
    Q = np.diag([0.0] * 3 + [0.01] * 3)  # a little velocity damping
    cost = EndEffectorCost(6, 3, [0], target[None], 1e-3 * np.eye(3), Q=Q)
    solver = ILQR(horizon, 6, 3, u_min=-limit * np.ones(3), u_max=limit * np.ones(3), gamma=0.95, max_iter=20)

    x = np.zeros(6)
    plan = solver.solve(x, F, f, cost)
    print(f"target {np.round(target, 3)} m, torque limit {limit} N, horizon {horizon}")
    print("first plan, total cost per iteration:")
    for i, c in enumerate(plan.costs):
        print(f"  iteration {i:2d}: {c: .6f}")
    print(f"  status: {plan.status.name}, {plan.iterations} iterations")

    u_warm = plan.u
    times = []
    for t in range(steps):
        start = time.perf_counter()
        plan = solver.solve(x, F, f, cost, u_warm)
        times.append(time.perf_counter() - start)
        u = plan.u[0]
        x = F[0] @ np.concatenate([x, u]) + f[0]
        u_warm = np.vstack([plan.u[1:], plan.u[-1:]])  # shift by one step
        if t % 10 == 9 or t == steps - 1:
            print(f"step {t + 1:3d}: distance {cost.distance(x) * 100:6.2f} cm, |u| {np.abs(u).max():.2f} N")
    final = cost.distance(x)
    print(f"final distance {final * 100:.2f} cm; median MPC solve {np.median(times) * 1e6:.0f} us")
    return final
