"""``pamcts nsgym submission``: our entry written into a checkout of the AAMAS 2026 competition template."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_parser(sub: Any) -> None:
    """The ``nsgym`` command and its ``submission`` action."""
    ns = sub.add_parser("nsgym", help="NS-Gym and the AAMAS 2026 competition: write our entry into the template")
    actions = ns.add_subparsers(dest="action", required=True)
    sm = actions.add_parser("submission", help="write submission.py and src/AAMAS_Comp/agent.py into a checkout of the "
                            "competition template (github.com/scope-lab-vu/ns-gym-comp-template)")
    sm.add_argument("--template", required=True, type=Path, metavar="DIR", help="the template's checkout")
    g = sm.add_mutually_exclusive_group()
    g.add_argument("--budget-ms", type=float, default=None,
                   help="PA-MCTS's wall-clock budget per decision, milliseconds (default 20)")
    g.add_argument("--iterations", type=int, default=None, help="PA-MCTS's search iterations per decision instead")
    sm.add_argument("--model-free", default="ppo", metavar="ppo|sac|MODULE:CALLABLE",
                    help="the agent of the envs PA-MCTS does not play (those it has no agent for, and those of "
                         "--model-free-env): ppo or sac, the template's shipped Ant-v5 policies (default ppo), or "
                         "MODULE:CALLABLE, a function of the env id returning an agent with get_action(obs)")
    sm.add_argument("--model-free-env", action="append", default=[], metavar="ENV_ID",
                    help="an env id played by the model-free agent although PA-MCTS plans on it (repeatable; e.g. "
                         "Ant-v5, whose PA-MCTS decisions take tens of milliseconds)")


def run(args: argparse.Namespace) -> int:
    """Write the entry and say what plays each env and what to do next."""
    from agent.experiments.submission import SubmissionOptions, write_submission
    from agent.nsgym import env_ids

    budget = 20.0 if args.budget_ms is None and args.iterations is None else args.budget_ms
    options = SubmissionOptions(budget_ms=budget, iterations=args.iterations, model_free=args.model_free,
                                model_free_envs=tuple(args.model_free_env))
    written = write_submission(args.template, options)
    for path, backup in written:
        kept = f" (the file that was there: {backup.name})" if backup is not None else ""
        print(f"wrote {path}{kept}")
    per = f"{budget:g} ms" if budget is not None else f"{args.iterations} iterations"
    print(f"PA-MCTS ({per} a decision): {', '.join(i for i in env_ids() if i not in options.model_free_envs)}")
    print(f"model-free, not PA-MCTS: {', '.join(options.model_free_envs) + ' and ' if options.model_free_envs else ''}"
          f"every env id pamcts does not plan on, through {options.model_free_text()}")
    root = Path(__file__).resolve().parents[2]
    source = str(root) if (root / "pyproject.toml").is_file() else "pamcts"
    print(f"next: install pamcts where the template runs (uv pip install -e '{source}[nsgym]'), then in "
          f"{args.template}: pytest && python evaluator.py")
    return 0
