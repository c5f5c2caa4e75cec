"""The anchor a user would otherwise pick: a nonlinear MPC of the same vehicle and scene with
CasADi + IPOPT, timed in the same run as the SMPC agent (observation to action).

    python benchmarks/bench_nmpc.py [--rounds 3] [--steps 200] [--horizon 40]

Scene: ``Crosswind-v0`` with one static obstacle at s = 70 m (bench_planner's OBST1), seed 0.
The NMPC: multiple shooting over T steps of dt (CasADi SX, ``nlpsol``), one RK4 step of the
nonlinear road-aligned bicycle (exact slip angles, the aerodynamic side force with the forecast
mean wind, thesis eq. 3.1-3.3; the same parameters as the env's plant) per interval; the
planner's cost weights (QPWeights: tracking, input, input rate) and input boxes and rate limits;
the road bounds of the observation; the obstacle as the same inflated ellipse the SMPC
linearises, kept out of (nonlinear constraint) with an L1 + quadratic slack (weight 1e5 on the
normalised ellipse), the obstacle moving at its observed velocity. No chance-constraint
tightening (the nominal NMPC a user would write). IPOPT (MUMPS), warm-started from the previous
solution shifted one step (primal and multipliers), tolerance 1e-6, at most 200 iterations.
Every controller drives its own closed loop; rounds interleave SMPC and NMPC episodes; medians
and the ratio are from the same run.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import smpc_gym  # noqa: F401
from smpc_gym.agents import SMPCAgent, decode_observation
from smpc_gym.envs.actuators import input_to_command
from smpc_gym.planning import PlannerSettings

OBST1 = [{"s0": 70.0}]
_JIT = {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"], "verbose": False}}
"""``--jit``: CasADi compiles the NLP's functions (cost, constraints, derivatives) to C at
setup (a C compiler; minutes on this host, and here no faster per iteration than its SX
virtual machine)."""


class CasadiNMPC:
    """Nonlinear MPC of the env's vehicle: CasADi SX expressions, ``nlpsol`` with IPOPT."""

    SLACK_WEIGHT = 1e5
    """L1 weight on the normalised ellipse slack (1 = the full ellipse): large enough that
    the slack stays 0 whenever passing is possible (exact penalty)."""

    def __init__(self, env, horizon: int = 40, jit: bool = False):
        import casadi as ca

        cfg = env.unwrapped.config
        p, dt, T = cfg.params, cfg.dt, horizon
        self.params, self.T = p, T
        w = PlannerSettings().weights
        self._stretch = PlannerSettings().ellipse_stretch
        X, U, E = ca.SX.sym("X", 6, T + 1), ca.SX.sym("U", 2, T), ca.SX.sym("E", T)
        x0, u_prev, wind = ca.SX.sym("x0", 6), ca.SX.sym("up", 2), ca.SX.sym("w", T)
        obst = ca.SX.sym("o", 6)  # ds, dey, vs, vey, semi-axis along s, across
        ref = ca.SX.sym("ref", 3)  # ey_ref, v_ref, curvature
        w_x = float(cfg.wind.longitudinal)
        kappa = ref[2]

        def rhs(x, u, w_y):
            vx, vy, r, ep, ey = x[0], x[1], x[2], x[3], x[4]
            d, ax = u[0], u[1]
            vxe = ca.fmax(vx, p.vx_min)
            fyf = -p.C_f * (-d + ca.atan((vy + p.a * r) / vxe))
            fyr = -p.C_r * ca.atan((vy - p.b * r) / vxe)
            ce, se = ca.cos(ep), ca.sin(ep)
            ux = vx - (w_x * ce + w_y * se)
            uy = (-w_x * se + w_y * ce) - vy
            beta = ca.fmin(ca.fmax(ca.atan2(uy, ux), -p.beta_sat), p.beta_sat)
            yw = 0.5 * p.rho * p.side_area * p.c_y_beta * beta * (ux * ux + uy * uy)
            sdot = (vx * ce - vy * se) / (1.0 - kappa * ey)
            return ca.vertcat(vy * r + ax,
                              -vx * r + 2.0 / p.m * (fyf * ca.cos(d) + fyr) + yw / p.m,
                              2.0 / p.I_z * (p.a * fyf * ca.cos(d) - p.b * fyr)
                              + p.x_cp * yw / p.I_z,
                              r - kappa * sdot, vx * se + vy * ce, sdot)

        q = np.asarray(w.q, float)
        cost, g_dyn, g_rate, g_obs = 0, [X[:, 0] - x0], [], []
        for k in range(T):
            xk, uk = X[:, k], U[:, k]
            k1 = rhs(xk, uk, wind[k])
            k2 = rhs(xk + 0.5 * dt * k1, uk, wind[k])
            k3 = rhs(xk + 0.5 * dt * k2, uk, wind[k])
            k4 = rhs(xk + dt * k3, uk, wind[k])
            g_dyn.append(X[:, k + 1] - (xk + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)))
            prev = u_prev if k == 0 else U[:, k - 1]
            g_rate.append(uk - prev)
            xn = X[:, k + 1]
            f = w.q_terminal if k == T - 1 else 1.0
            err = ca.vertcat(xn[0] - ref[1], xn[1], xn[2], xn[3], xn[4] - ref[0])
            cost += f * ca.sumsqr(ca.sqrt(q[:5]) * err)
            cost += w.r[0] * uk[0] ** 2 + w.r[1] * uk[1] ** 2
            cost += w.rd[0] * (uk[0] - prev[0]) ** 2 + w.rd[1] * (uk[1] - prev[1]) ** 2
            t = (k + 1) * dt
            so, eo = obst[0] + obst[2] * t, obst[1] + obst[3] * t
            g_obs.append(((xn[5] - so) / obst[4]) ** 2 + ((xn[4] - eo) / obst[5]) ** 2 + E[k])
            cost += self.SLACK_WEIGHT * E[k] + w.slack_quadratic * E[k] ** 2
        z = ca.vertcat(ca.vec(X), ca.vec(U), E)
        g = ca.vertcat(*g_dyn, *g_rate, *g_obs)
        par = ca.vertcat(x0, u_prev, wind, obst, ref)
        self.solver = ca.nlpsol("nmpc", "ipopt", {"x": z, "f": cost, "g": g, "p": par},
                                {"print_time": False, "ipopt.sb": "yes", "ipopt.print_level": 0,
                                 "ipopt.tol": 1e-6, "ipopt.max_iter": 200,
                                 "ipopt.warm_start_init_point": "yes",
                                 **(_JIT if jit else {})})
        n_x, n_u = 6 * (T + 1), 2 * T
        du = np.array([p.delta_rate_max, p.a_rate_max]) * dt
        self._lbg = np.r_[np.zeros(6 * (T + 1)), np.tile(-du, T), np.ones(T)]
        self._ubg = np.r_[np.zeros(6 * (T + 1)), np.tile(du, T), np.full(T, np.inf)]
        lbx, ubx = np.full(n_x + n_u + T, -np.inf), np.full(n_x + n_u + T, np.inf)
        lbx[n_x:n_x + n_u] = np.tile([-p.delta_max, p.a_min], T)
        ubx[n_x:n_x + n_u] = np.tile([p.delta_max, p.a_max], T)
        lbx[n_x + n_u:] = 0.0
        self._lbx, self._ubx, self._nx, self._nu = lbx, ubx, n_x, n_u
        self._prev = None
        self.failures = 0
        self.iterations: list[int] = []

    def reset(self) -> None:
        self._prev = None

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The normalised action of one NMPC solve from the observation."""
        T, p, n_x, n_u = self.T, self.params, self._nx, self._nu
        inp = decode_observation(obs)
        o = inp.obstacles
        live = np.flatnonzero(o[:, 0] > 0.5)
        if live.size:
            i = live[np.argmin(np.abs(o[live, 1]))]
            a = self._stretch * o[i, 5]
            b = o[i, 6] / np.sqrt(1.0 - 1.0 / self._stretch ** 2)
            ob = [o[i, 1], inp.x0[4] + o[i, 2], o[i, 3], o[i, 4], a, b]  # e_y: absolute
        else:  # nothing seen: a far-away dummy
            ob = [1e4, 0.0, 0.0, 0.0, 1.0, 1.0]
        par = np.r_[inp.x0, inp.u_prev, inp.wind_mean[:T], ob,
                    inp.ey_ref, inp.v_ref, float(inp.curvature[0])]
        lbx, ubx = self._lbx.copy(), self._ubx.copy()
        lbx[4:n_x:6], ubx[4:n_x:6] = inp.ey_min, inp.ey_max  # road bounds on e_y
        lbx[4], ubx[4] = -np.inf, np.inf  # x_0 is measured, not constrained
        args = dict(p=par, lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg)
        if self._prev is None:
            xs = np.tile(inp.x0[:, None], (1, T + 1))
            xs[5] = inp.x0[0] * 0.05 * np.arange(T + 1)
            args["x0"] = np.r_[xs.T.ravel(), np.zeros(n_u + T)]
        else:
            z, lam_x, lam_g = self._prev
            xs = z[:n_x].reshape(T + 1, 6)
            xs = np.r_[xs[1:], xs[-1:]]
            xs[:, 5] -= xs[0, 5]
            xs[0] = inp.x0
            us = z[n_x:n_x + n_u].reshape(T, 2)
            args["x0"] = np.r_[xs.ravel(), np.r_[us[1:], us[-1:]].ravel(),
                               np.r_[z[n_x + n_u + 1:], 0.0]]
            args["lam_x0"], args["lam_g0"] = lam_x, lam_g
        sol = self.solver(**args)
        self.iterations.append(int(self.solver.stats()["iter_count"]))
        if not self.solver.stats()["success"]:
            self.failures += 1  # IPOPT's last iterate is used, counted
        z = np.asarray(sol["x"]).ravel()
        self._prev = (z, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        return input_to_command(z[n_x:n_x + 2], p)


def episode(make_controller, steps: int) -> tuple[np.ndarray, float, int]:
    """Step times (ms), the minimum true clearance (m) and collisions of one closed loop."""
    env = gym.make("smpc_gym/Crosswind-v0", obstacles=OBST1)
    ctrl, act = make_controller(env)
    obs, _ = env.reset(seed=0)
    times, clear, hits = [], np.inf, 0
    for _ in range(steps):
        t = time.perf_counter()
        a = act(obs)
        times.append(time.perf_counter() - t)
        obs, _, te, tr, info = env.step(a)
        clear = min(clear, info["clearance"])
        hits += bool(info["collision"])
        if te or tr:
            break
    return np.asarray(times[5:]) * 1e3, clear, hits


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--horizon", type=int, default=40)
    ap.add_argument("--jit", action="store_true", help="compile the NLP's functions to C")
    args = ap.parse_args(argv)
    T = args.horizon

    def smpc(env):
        ag = SMPCAgent(env, p=0.9, horizon=T)
        return ag, lambda o: ag.predict(o)[0]

    nmpc_objs = []

    def nmpc(env):
        if nmpc_objs:  # one NMPC object (and one setup) for all rounds
            nmpc_objs[0].reset()
            return nmpc_objs[0], nmpc_objs[0].act
        c = CasadiNMPC(env, T, jit=args.jit)
        nmpc_objs.append(c)
        return c, c.act

    res = {"SMPC (default solver)": [], "CasADi + IPOPT NMPC": []}
    extra = {k: [] for k in res}
    for r in range(args.rounds):
        for name, make in (("SMPC (default solver)", smpc), ("CasADi + IPOPT NMPC", nmpc)):
            ms, clear, hits = episode(make, args.steps)
            res[name].append(ms)
            extra[name].append((clear, hits))
        print(f"round {r + 1}: " + ", ".join(f"{k} {np.median(v[-1]):.2f} ms"
                                             for k, v in res.items()), flush=True)
    print(f"\nCrosswind-v0, one obstacle, T = {T}, {args.rounds} interleaved rounds of "
          f"{args.steps} steps (observation to action):\n")
    print("| controller | median ms | p95 ms | p99 ms | max ms | min clearance m | "
          "collisions |")
    print("|---|---|---|---|---|---|---|")
    med = {}
    for name, v in res.items():
        ms = np.concatenate(v)
        med[name] = float(np.median(ms))
        cl = min(c for c, _ in extra[name])
        hits = sum(h for _, h in extra[name])
        print(f"| {name} | {med[name]:.2f} | {np.percentile(ms, 95):.2f} | "
              f"{np.percentile(ms, 99):.2f} | {ms.max():.2f} | {cl:.2f} | {hits} |")
    fails = sum(c.failures for c in nmpc_objs)
    its = np.concatenate([c.iterations for c in nmpc_objs])
    print(f"\nNMPC / SMPC median: {med['CasADi + IPOPT NMPC'] / med['SMPC (default solver)']:.1f}x"
          f"; IPOPT iterations median {np.median(its):.0f} (max {its.max()}); solves that did "
          f"not converge: {fails}")


if __name__ == "__main__":
    main()
