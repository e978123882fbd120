"""UCT search: compiled kernel for CartPole / tabular models, plain-Python reference for any model."""

from agent.search.types import Budget, Search, SearchConfig, SearchResult

__all__ = ["Budget", "Search", "SearchConfig", "SearchResult"]
