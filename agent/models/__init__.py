"""The generative models, one module per environment, and what they share (:mod:`agent.models.base`).

Models are looked up by environment name through the registry (:mod:`agent.envs`), not here.
"""

from agent.models.base import GAMMA, Model, ParamError

__all__ = ["GAMMA", "Model", "ParamError"]
