"""UCT search: compiled kernel for CartPole / tabular models, plain-Python reference for any model."""

from agent.search.types import Budget, SearchConfig, SearchResult

__all__ = ["Budget", "SearchConfig", "SearchResult"]
