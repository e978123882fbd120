"""Our entry, written into a checkout of the AAMAS 2026 competition template: :func:`write_submission`.

The template (GitHub ``scope-lab-vu/ns-gym-comp-template``) imports ``submission.get_agent(env_id)`` and its
evaluator dispatches on the agent's class: an ``AAMAS_Comp.base_agent.ModelBasedAgent`` is called with
``validate_and_get_action(obs, planning_env)``, anything else as model-free with the action space. Its tests
also ask for ``MyModelBasedAgent`` and ``MyModelFreeAgent`` in ``AAMAS_Comp.agent``. We write both files:
``MyModelBasedAgent`` delegates to :func:`agent.nsgym.get_agent` (PA-MCTS) for every env id it plans on, and
``MyModelFreeAgent`` acts through a model-free agent for the rest (env ids pamcts does not plan on, and those
``model_free_envs`` names): the template's shipped PPO or SAC for ``Ant-v5``, or a ``module:callable`` of the user's.
PA-MCTS plays the template's ``Ant-v5`` with the template's own PPO as its stale policy (``agent/checkpoints/
ppo_ant.npz``). A file there that we did
not write is kept beside it as ``NAME.before-pamcts``.
"""

from __future__ import annotations

import string
from dataclasses import dataclass
from pathlib import Path

from agent.models.base import ParamError

#: The first line of every file we write (a file with it is ours to overwrite).
MARK = "# Written by `pamcts nsgym submission`; run it again rather than editing this file."
#: The files of the template we write, relative to its root.
FILES = ("submission.py", "src/AAMAS_Comp/agent.py")
#: What a checkout of the template has (the files its evaluator imports).
TEMPLATE_HAS = ("evaluator.py", "src/AAMAS_Comp/base_agent.py", "src/AAMAS_Comp/__init__.py")
#: The template's shipped model-free agents (``models/``), for its continuous-action env.
SHIPPED = ("ppo", "sac")
SHIPPED_ENV = "Ant-v5"
BACKUP = ".before-pamcts"


@dataclass(frozen=True)
class SubmissionOptions:
    """What the written entry does: PA-MCTS's budget a decision (``budget_ms`` and / or ``iterations``, as
    :class:`agent.nsgym.AgentOptions` takes them) and ``model_free``, the agent of the envs PA-MCTS has no agent
    for: ``"ppo"`` / ``"sac"`` (the template's shipped ``Ant-v5`` policies) or ``"module:callable"``, a function
    of the env id that returns an agent with ``get_action(obs)``; ``model_free_envs``: env ids the model-free agent
    plays although PA-MCTS plans on them."""

    budget_ms: float | None = 20.0
    iterations: int | None = None
    model_free: str = "ppo"
    model_free_envs: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        from agent.nsgym import AgentOptions

        if self.iterations is not None and self.iterations < 1:
            raise ParamError("iterations", f"{self.iterations!r} is outside the accepted range [1, 1e8]")
        AgentOptions(budget_ms=self.budget_ms, iterations=self.iterations)  # validates the budget
        module, sep, name = self.model_free.partition(":")
        if self.model_free not in SHIPPED and not (sep and module and name.isidentifier()):
            raise ParamError("model_free", f"{self.model_free!r}; accepted: {', '.join(SHIPPED)} or MODULE:CALLABLE")
        from agent.nsgym import env_ids

        unknown = [e for e in self.model_free_envs if e not in env_ids()]
        if unknown:
            raise ParamError("model_free_env", f"{unknown[0]!r} is not an env id PA-MCTS plans on; accepted: "
                                               f"{', '.join(env_ids())}")

    def pamcts_options(self) -> dict[str, float | int | None]:
        """The keyword options of :func:`agent.nsgym.get_agent`."""
        return {"budget_ms": self.budget_ms, "iterations": self.iterations}

    def model_free_text(self) -> str:
        """What plays the envs PA-MCTS does not, in words."""
        if self.model_free in SHIPPED:
            return f"the template's shipped {self.model_free.upper()} on {SHIPPED_ENV} (models/)"
        return f"{self.model_free}(env_id)"


def check_template(root: Path) -> None:
    """Raise :class:`ParamError` unless ``root`` is a checkout of the competition template."""
    missing = [name for name in TEMPLATE_HAS if not (root / name).is_file()]
    if missing:
        raise ParamError("template", f"{str(root)!r} is not a checkout of the competition template (no "
                                     f"{', '.join(missing)}); clone github.com/scope-lab-vu/ns-gym-comp-template")


def write_submission(root: Path, options: SubmissionOptions) -> list[tuple[Path, Path | None]]:
    """Write our ``submission.py`` and ``src/AAMAS_Comp/agent.py`` into the template at ``root``; each file's path
    and, where one was made, its backup (a file there that we did not write, kept as ``NAME.before-pamcts``)."""
    from agent import __version__

    root = Path(root)
    check_template(root)
    texts = {"submission.py": _SUBMISSION, "src/AAMAS_Comp/agent.py": _AGENT}
    fill = {"mark": MARK, "version": __version__, "options": repr(options.pamcts_options()),
            "model_free": repr(options.model_free), "shipped": repr(SHIPPED), "shipped_env": repr(SHIPPED_ENV),
            "model_free_text": options.model_free_text(), "model_free_envs": repr(tuple(options.model_free_envs))}
    plan = []
    for name in FILES:
        path = root / name
        backup = None
        if path.exists() and not path.read_text(errors="replace").startswith(MARK):
            backup = path.with_name(path.name + BACKUP)
            if backup.exists():
                raise ParamError("template", f"{name} is not ours and {backup.name} exists already: move one away")
        plan.append((path, backup, string.Template(texts[name]).substitute(fill)))
    for path, backup, text in plan:
        if backup is not None:
            path.replace(backup)
        path.write_text(text)
    return [(path, backup) for path, backup, _ in plan]


_SUBMISSION = '''$mark
"""The competition entry of pamcts $version: PA-MCTS where it plans, a model-free agent elsewhere.

``get_agent(env_id)`` (called by ``evaluator.py``): for every env id pamcts's ``agent.nsgym`` plans on
(``MyModelBasedAgent.plans``: FrozenLake-v1, CartPole-v1 and Ant-v5 among them) PA-MCTS, a ``ModelBasedAgent``,
at the budget below; for the others and those of ``MODEL_FREE_ENVS``, $model_free_text, a ``ModelFreeAgent``.
"""

from pathlib import Path

from AAMAS_Comp.agent import MyModelBasedAgent, MyModelFreeAgent

#: pamcts's agent.nsgym.get_agent options: the budget of one decision.
PAMCTS_OPTIONS = $options
#: The envs PA-MCTS does not play: "ppo" / "sac" (the template's shipped policies), or "module:callable".
MODEL_FREE = $model_free
#: Env ids the model-free agent plays although PA-MCTS plans on them.
MODEL_FREE_ENVS = $model_free_envs
MODELS = Path(__file__).resolve().parent / "models"


def get_agent(env_id: str):
    """Our agent for ``env_id``: PA-MCTS where pamcts plans on it, else the model-free agent."""
    if env_id not in MODEL_FREE_ENVS and MyModelBasedAgent.plans(env_id):
        return MyModelBasedAgent(env_id, **PAMCTS_OPTIONS)
    return MyModelFreeAgent.named(MODEL_FREE, env_id, MODELS)
'''

_AGENT = '''$mark
"""The agents of pamcts $version's competition entry (``submission.py`` configures them).

``MyModelBasedAgent``: PA-MCTS, pamcts's ``agent.nsgym.get_agent(env_id, **options)``; it reads the planning env
(or, without notification, estimates the drift from its own transitions), plans on pamcts's compiled model
and mixes the stale Q (or, on $shipped_env, the template's own PPO) it ships. ``MyModelFreeAgent``: acts through
another agent for the envs PA-MCTS does not play: the template's shipped PPO or SAC on $shipped_env, or a
``module:callable`` of yours.
"""

import importlib
from typing import Dict

from AAMAS_Comp.base_agent import ModelBasedAgent, ModelFreeAgent

SHIPPED = $shipped
SHIPPED_ENV = $shipped_env


class MyModelBasedAgent(ModelBasedAgent):
    """PA-MCTS on ``env_id`` (one of ``agent.nsgym.env_ids()``); ``options``: ``agent.nsgym.AgentOptions`` fields."""

    def __init__(self, env_id: str = "FrozenLake-v1", **options):
        super().__init__()
        from agent.nsgym import get_agent

        self.env_id = env_id
        self.pamcts = get_agent(env_id, **options)

    @staticmethod
    def plans(env_id: str) -> bool:
        """Whether pamcts plans on ``env_id``."""
        from agent.nsgym import env_ids

        return env_id in env_ids()

    def get_action(self, obs: Dict, planning_env):
        return self.pamcts.get_action(obs, planning_env)

    def set_seed(self, seed):
        self.pamcts.set_seed(seed)


class MyModelFreeAgent(ModelFreeAgent):
    """Acts through ``inner`` (anything with ``get_action(obs)``)."""

    def __init__(self, inner=None):
        super().__init__()
        if inner is None or not callable(getattr(inner, "get_action", None)):
            raise ValueError(f"MyModelFreeAgent needs an agent with get_action(obs), got {inner!r}")
        self.inner = inner

    @classmethod
    def named(cls, kind: str, env_id: str, models):
        """The model-free agent ``kind`` for ``env_id``: "ppo" / "sac", the template's shipped policies for
        ``SHIPPED_ENV`` under ``models``, or "module:callable" called with ``env_id``."""
        if kind in SHIPPED:
            if env_id != SHIPPED_ENV:
                raise ValueError(f"{env_id!r}: this entry plays the pamcts envs and {SHIPPED_ENV}")
            return cls(_shipped(kind, models))
        module, _, name = kind.partition(":")
        return cls(getattr(importlib.import_module(module), name)(env_id))

    def get_action(self, obs: Dict):
        return self.inner.get_action(obs)

    def set_seed(self, seed):
        if callable(getattr(self.inner, "set_seed", None)):
            self.inner.set_seed(seed)
        elif hasattr(getattr(self.inner, "model", None), "set_random_seed"):
            self.inner.model.set_random_seed(seed)


def _shipped(kind: str, models):
    """The template's shipped Stable-Baselines3 policy ``kind`` for ``SHIPPED_ENV``, loaded as its example does."""
    if kind == "sac":
        from AAMAS_Comp.examples.agents import AAMASCompBaselineSAC

        return AAMASCompBaselineSAC(model_path=str(models / "sac_ant" / "sac_ant.zip"))
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from AAMAS_Comp.examples.agents import AAMASCompBaselinePPO

    norm = VecNormalize.load(str(models / "ppo_ant" / "ppo_ant_vecnormalize.pkl"),
                             DummyVecEnv([lambda: gym.make(SHIPPED_ENV)]))
    norm.training, norm.norm_reward = False, False
    return AAMASCompBaselinePPO(model_path=str(models / "ppo_ant" / "ppo_ant.zip"), vec_normalize=norm)
'''

__all__ = ["FILES", "MARK", "SubmissionOptions", "check_template", "write_submission"]
