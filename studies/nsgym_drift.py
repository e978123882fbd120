"""How the NS-Gym agent's α and anticipation options fare under drift (what docs/nsgym.md's rules rest on).

FrozenLake runs in a stand-in of NS-Gym's drifting FrozenLake, built on our model (its transitions equal
NS-Gym's, ``tests/e2e/test_nsgym.py``): the intended-move probability drops by ``k`` at the start of every
step, the planning env it hands out carries the current slip (full) or the initial one (none), as
NS-Gym's does — and it steps in microseconds where NS-Gym's FrozenLake takes ~100 ms (its Wasserstein
distance), so a variant gets 200 episodes. CartPole runs in NS-Gym's own env (the competition example).

    python studies/nsgym_drift.py --out results      # writes results/nsgym_drift.md and .json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from nsgym import lake_exact  # studies/nsgym.py

from agent.worlds.nsgym import LAKE_MAP, cart_env


class DriftingLake:
    """NS-Gym's FrozenLake drift on our model: p -k at the start of every step, 100-step limit."""

    def __init__(self, level: str, k: float) -> None:
        from agent.envs import get

        self.spec, self.level, self.k = get("frozenlake"), level, k
        self.desc = np.array([[c.encode() for c in row] for row in LAKE_MAP])

    def reset(self, seed: int) -> dict[str, Any]:
        self.rng = np.random.default_rng(seed)
        self.p, self.t, self.cell = 1.0, 0, 0
        return {"state": 0}

    def get_planning_env(self) -> Any:
        p = self.p if self.level == "full" else 1.0
        return SimpleNamespace(unwrapped=SimpleNamespace(desc=self.desc), transition_prob=[p, (1 - p) / 2, (1 - p) / 2],
                               t=self.t, delta_change_notification=self.level == "full")

    def step(self, action: int) -> tuple[dict[str, Any], float, bool, bool]:
        from agent.models.frozenlake import FrozenLakeParams
        from agent.models.tabular import TabularState

        self.p = max(0.0, self.p - self.k)
        model = self.spec.make_model(FrozenLakeParams.from_p(self.p, desc=LAKE_MAP))
        state, reward, done = model.step(TabularState(self.cell, self.t), action, self.rng)
        self.cell, self.t = state.cell, self.t + 1
        return {"state": self.cell}, reward, done, self.t >= 100


def episodes(env: Any, options: dict[str, Any], env_id: str, n: int, seed0: int) -> dict[str, Any]:
    """``n`` episodes of the agent with ``options``; mean ± s.e., decision ms, α sweeps."""
    from agent.nsgym import get_agent

    agent = get_agent(env_id, **options)
    returns, ms = [], []
    for ep in range(n):
        obs = env.reset(seed0 + ep)
        obs = obs[0] if isinstance(obs, tuple) else obs
        total, done = 0.0, False
        while not done:
            planning = env.get_planning_env()
            t0 = time.perf_counter()
            action = agent.get_action(obs, planning)
            ms.append((time.perf_counter() - t0) * 1e3)
            out = env.step(action)
            obs, reward, done = out[0], float(getattr(out[1], "reward", out[1])), out[2] or out[3]
            total += reward
        returns.append(total)
    r = np.asarray(returns)
    return {"mean": float(r.mean()), "se": float(r.std(ddof=1) / np.sqrt(n)), "episodes": n,
            "ms_mean": float(np.mean(ms)), "ms_p50": float(np.median(ms)), "sweeps": len(agent.sweeps),
            "sweep_ms": float(np.mean([s["ms"] for s in agent.sweeps])) if agent.sweeps else 0.0}


LAKE_VARIANTS = [  # (name, k, level, options)
    ("α = 0", 0.025, "full", {"unroll": False}),
    ("α rule: moved 0.1, every 10", 0.025, "full", {"unroll": False, "alpha": None}),
    ("α rule: moved 0.2, every 10", 0.025, "full", {"unroll": False, "alpha": None,
                                                    "alpha_rule": {"distance": 0.2}}),
    ("α rule: every decision", 0.025, "full", {"unroll": False, "alpha": None,
                                               "alpha_rule": {"distance": 0.0, "every": 1}}),
    ("anticipate 0", 0.025, "full", {"unroll": False, "anticipate": 0.0}),
    ("anticipate 1", 0.025, "full", {"unroll": False}),
    ("anticipate 3", 0.025, "full", {"unroll": False, "anticipate": 3.0}),
    ("unrolled trend", 0.025, "full", {"unroll": True}),
    ("anticipate 1", 0.05, "full", {"unroll": False}),
    ("unrolled trend", 0.05, "full", {"unroll": True}),
    ("anticipate 1 (estimate)", 0.025, "none", {"unroll": False}),
    ("unrolled trend (estimate)", 0.025, "none", {"unroll": True}),
    ("anticipate 1 (estimate)", 0.05, "none", {"unroll": False}),
    ("unrolled trend (estimate)", 0.05, "none", {"unroll": True}),
    ("defaults, 20 ms", 0.025, "full", {"iterations": None, "budget_ms": 20.0}),
    ("defaults, 20 ms", 0.025, "none", {"iterations": None, "budget_ms": 20.0}),
]
CART_VARIANTS = [("anticipate 0", 0.0), ("anticipate 1", 1.0), ("anticipate 10", 10.0)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=200, help="FrozenLake episodes per variant")
    ap.add_argument("--cart-episodes", type=int, default=8, help="CartPole episodes per variant")
    ap.add_argument("--out", type=Path, default=Path("results"))
    ap.add_argument("--costs-only", action="store_true", help="only the per-step re-planning costs")
    args = ap.parse_args(argv)
    if args.costs_only:
        warnings.filterwarnings("ignore")
        for name, us in rebuild_costs():
            print(f"{name}: {us:.0f} µs")
        return 0
    if args.episodes < 2 or args.cart_episodes < 2:
        print("error: --episodes and --cart-episodes must be >= 2", file=sys.stderr)
        return 2
    warnings.filterwarnings("ignore")
    rows = []
    for name, k, level, opts in LAKE_VARIANTS:
        row = episodes(DriftingLake(level, k), {"iterations": 100, "budget_ms": None, **opts}, "FrozenLake-v1",
                       args.episodes, 1000)
        rows.append({"env": f"FrozenLake 4x4, p -{k}/step", "level": level, "variant": name, **row})
        print(rows[-1], flush=True)
    for level in ("full", "none"):
        for name, ahead in CART_VARIANTS:
            env = cart_env(0.1)(level)
            row = episodes(_Gym(env), {"iterations": 20, "budget_ms": None, "anticipate": ahead}, "CartPole-v1",
                           args.cart_episodes, 42)
            rows.append({"env": "CartPole, masspole +0.1/step", "level": level, "variant": name, **row})
            print(rows[-1], flush=True)
    costs = rebuild_costs()
    discount = [(k, g, greedy_on_schedule(k, g)) for k in (0.01, 0.025, 0.05) for g in (0.99, 0.995, 0.999)]
    exact = {k: lake_exact(k) for k in (0.025, 0.05)}
    command = "python studies/nsgym_drift.py " + " ".join(argv if argv is not None else sys.argv[1:])
    args.out.mkdir(parents=True, exist_ok=True)
    record = {"command": command, "rows": rows, "exact": exact, "costs_us": costs, "discount": discount}
    (args.out / "nsgym_drift.json").write_text(json.dumps(record, indent=1) + "\n")
    lines = ["# NS-Gym agent: α and anticipation under drift", "",
             f"`{command}` on a loaded 2-core machine. FrozenLake: 100 iterations a decision (unless 20 ms), "
             "seeds 1000 on; "
             "CartPole: 20 iterations, seeds 42 on. Return mean ± s.e.; ms: decision mean / median.",
             f"Exact FrozenLake values (our DP): k = 0.025: optimum {exact[0.025]['schedule_aware']:.3f}, "
             f"slip-stays {exact[0.025]['slip_stays']:.3f}; k = 0.05: optimum {exact[0.05]['schedule_aware']:.3f}, "
             f"slip-stays {exact[0.05]['slip_stays']:.3f}.", "",
             "| env | notification | variant | return | episodes | ms mean / p50 | α sweeps (mean ms) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['env']} | {r['level']} | {r['variant']} | {r['mean']:.3f} ± {r['se']:.3f} | "
                     f"{r['episodes']} | {r['ms_mean']:.2f} / {r['ms_p50']:.2f} | "
                     f"{r['sweeps']} ({r['sweep_ms']:.0f}) |")
    lines += ["", "Re-planning on drifted params, per step (median µs of 300 calls):", "",
              "| piece | µs |", "|---|---|"]
    lines += [f"| {name} | {us:.0f} |" for name, us in costs]
    lines += ["", "What the unrolled search converges to: the policy greedy on the γ-optimal Q of the unrolled "
              "schedule, evaluated exactly on it (FrozenLake 4x4):", "",
              "| p drop a step | γ | value |", "|---|---|---|"]
    lines += [f"| {k} | {g} | {v:.3f} |" for k, g, v in discount]
    (args.out / "nsgym_drift.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out / 'nsgym_drift.md'}")
    return 0


def greedy_on_schedule(k: float, gamma: float, steps: int = 100) -> float:
    """Exact value, on FrozenLake's true schedule, of the policy greedy on the γ-optimal Q of the unrolled
    schedule: what the agent's unrolled search converges to at discount γ."""
    from nsgym import slip_ahead_of  # studies/nsgym.py

    from agent.models.frozenlake import FrozenLakeParams, build_tables
    from agent.models.tabular import TabularModel
    from agent.models.unrolled import unrolled_model
    from agent.policies.optimal import q_values

    start = FrozenLakeParams.from_p(1.0, desc=LAKE_MAP)
    tables = [build_tables(slip_ahead_of(start, k, t)) for t in range(steps)]
    tb = unrolled_model(TabularModel("frozenlake", start, tables[0], steps), tables).tables
    q = q_values(tb, steps, gamma)
    v = np.zeros(tb.n_cells)
    for t in range(steps - 1, -1, -1):
        move = np.argmax(q[t], axis=1)
        v = (tb.probs * (tb.rbase + np.where(tb.done, 0.0, v[tb.nxt]))).sum(-1)[np.arange(tb.n_cells), move]
    return float(v[tb.start])


def rebuild_costs(repeat: int = 300) -> list[tuple[str, float]]:
    """Median µs of each per-step piece of re-planning on drifted params (FrozenLake 4x4; CartPole)."""
    from agent.models.frozenlake import FrozenLakeParams
    from agent.models.tabular import TabularState
    from agent.nsgym import get_agent, with_limit
    from agent.search.types import Budget

    def median_us(fn: Any) -> float:
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return float(np.median(times) * 1e6)

    lake = get_agent("FrozenLake-v1", iterations=100, budget_ms=None, unroll=False)
    env = DriftingLake("full", 0.025)
    env.reset(0)
    env.step(2)
    planning = env.get_planning_env()
    spec, adapter = lake.spec, lake.adapter
    raw = adapter.read(planning)
    params = spec.params_from_dict(raw)
    lake.get_action({"state": 0}, planning)
    models = [with_limit(spec.make_model(p), lake.max_steps)
              for p in (params, FrozenLakeParams.from_p(0.5, desc=LAKE_MAP))]
    turn = iter(range(10**9))

    def rebind() -> None:  # alternate between two drifted models, as consecutive steps do
        lake.search.rebind(models[next(turn) % 2], keep_graph=True)

    out = [("FrozenLake: read the planning env (map, slip)", median_us(lambda: adapter.read(planning))),
           ("FrozenLake: validated params from it", median_us(lambda: spec.params_from_dict(raw))),
           ("FrozenLake: the model's tables (built once per new p, then cached)",
            median_us(lambda: spec.make_model(params))),
           ("FrozenLake: re-bind the Bellman search", median_us(rebind)),
           ("FrozenLake: one search, 100 iterations",
            median_us(lambda: lake.search.search(TabularState(1, 1), 1, Budget(iterations=100), 0))),
           ("FrozenLake: a whole get_action, 100 iterations",
            median_us(lambda: lake.get_action({"state": 1}, planning)))]
    cart = get_agent("CartPole-v1", iterations=20, budget_ms=None)
    cenv = cart_env(0.1)("full")
    obs, _ = cenv.reset(seed=0)
    cplan = cenv.get_planning_env()
    cspec = cart.spec
    cparams = cspec.params_from_dict(cspec.nsgym.read(cplan))
    out += [("CartPole: read + validate the params",
             median_us(lambda: cspec.params_from_dict(cspec.nsgym.read(cplan)))),
            ("CartPole: the model + re-bind the compiled UCT",
             median_us(lambda: cart.search.rebind(cspec.make_model(cparams)))),
            ("CartPole: a whole get_action, 20 iterations", median_us(lambda: cart.get_action(obs, cplan)))]
    return out


class _Gym:
    """NS-Gym's env behind the stand-in's ``reset(seed)`` / ``step`` shape."""

    def __init__(self, env: Any) -> None:
        self.env = env

    def reset(self, seed: int) -> Any:
        return self.env.reset(seed=seed)[0]

    def get_planning_env(self) -> Any:
        return self.env.get_planning_env()

    def step(self, action: int) -> tuple:
        obs, reward, term, trunc, _ = self.env.step(action)
        return obs, reward, term, trunc


if __name__ == "__main__":
    raise SystemExit(main())
