"""pamcts agent: generative models, UCT / PA-MCTS search, and the tools built on them."""

__version__ = "0.1.0"
