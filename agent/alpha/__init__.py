"""α-selection: a quick low-iteration PA-MCTS sweep over an α grid on the changed model.

One implementation serves ``pamcts select-alpha``, ``evaluate --alpha auto``, ``reproduce`` and the
agent daemon. Short simulated episodes are played on the *model* (the up-to-date generative model,
not the world) with few iterations per decision. Common random numbers: episode i uses the same
start state, the same transition noise at step k and the same search seed at step k for every α, so
score differences come from α, not from luck. An episode is played for every α at once
(:func:`play_together`): the α that have acted alike so far share their state, so one search serves
them all, and where the search's values do not depend on its seed (``seed_free``) each (state, step) is
searched once per sweep. Successive halving prunes bad α: every surviving α is scored on the same
episodes, the better half survives, and each round adds ``episodes`` more (8, 16, 24, … episodes a
survivor). It prunes on rank alone (ties: below).

Ties. Scores a few simulated episodes apart often cannot tell α apart. Every sweep reports the α not
clearly worse than the best scored one (``tied``: paired differences on the episodes they all played,
less than one standard error below zero) and, when every α scored is among them, ``tie``. How it then
picks (``ties``): ``"best"`` (the paper's) takes the best mean, ties to the larger α, and halving keeps
the larger of two equal α; ``"smallest"`` (the tabular preset's) takes the smallest α not clearly worse
than the best among the last survivors, and halving keeps the smaller and never drops the smallest α
of the grid, which the sweep falls back to where it cannot tell α apart. The smallest α leans least on the
stale Q and most on the search on the up-to-date model, whose decisions only get better with more
budget; on the generated quality suite an episode sweep's α measured below α = 0 itself on tabular
models and the exact score (below) picks α = 0 on every cell (docs/defaults.md), so their preset mixes
with α = 0 unless a sweep is asked for, and a sweep's ties go the same way. The tables score reports
its ties the same way (jackknife standard errors) and keeps its own pick among exactly tied α.

Racing (``racing=z``) prunes only α that are *clearly* worse: thanks to the
common random numbers, α and the leader are compared episode by episode, and α is dropped when its
mean paired difference to the leader is more than ``z`` standard errors below zero. Survivors double
their episodes each round until one α is left or ``max_episodes`` is reached. Where the scores cannot
tell the α apart (every α scores ≈ 0 on a sparse reward), nothing is dropped on a tie, and the
finalists are compared on many more episodes than halving gives them.

Scoring on the tables (``score="tables"``, tabular models only) plays no
episodes at all. The search does not depend on α, so the searches from every reachable cell (common
random numbers: search k of a cell has the same seed for every α) give, for every α at once, the
action PA-MCTS would take after each of them: an estimate of PA-MCTS's action distribution per cell.
That stochastic policy is then evaluated *exactly*, by backward induction over the steps on the
model's transition tables, so an α is scored by its expected episode return with no outcome noise —
the noise that keeps episode sweeps from telling success rates a few points apart. Its standard
error (jackknife over groups of searches) is the search noise left. One approximation: a cell's
action distribution is searched at the sweep's start step and used at every step.

Scored exactly (``score="exact"``, the tabular preset's; also ``"tables"`` where the search allows it):
where the search is seed-free (the tabular preset's exact leaf: its values at a cell and step are the
optimal discounted values of its model, whatever the seed and the budget), PA-MCTS's policy is known
at every cell and step without sampling: the search's values of all cells at step t at once
(``exact_values``) mixed with the stale Q of step t. Each α's expected return over the whole horizon
is then computed by backward induction, exactly: no outcome noise and no search noise, so every
sweep seed picks the same α, and the best expected return wins (ties within :data:`EXACT_TIE`: the
tie rule). Where the search is not seed-free, ``"exact"`` plays episodes.

``searches=K`` runs one round of K searches at every reachable cell. By default (``searches=None``)
the searches come in adaptive rounds: ``ROUND_SEARCHES`` at every reachable cell first; then, while
some α could still be more than ``tolerance`` better than the leader (its jackknife-paired
difference to the leader plus ``TABLES_Z`` standard errors), another half of the searches so far,
spent where those open comparisons are noisiest. A cell's share follows the linearised effect of one
search there (how its action moves the value: the cell's occupancy times the action's Q, both under
the policy's own evaluation), so a cell that the contending policies rarely visit, or where every
search agrees, gets few. The rounds never spend more than ``SEARCH_TOTAL`` spread over the
reachable cells, at least ``MIN_SEARCHES`` each (what one round used to spend). Where the choice is plain after
one round, that is all it costs.

The package, by job: :mod:`~agent.alpha.config` (:class:`SweepConfig`, :class:`SweepResult`, the checks),
:mod:`~agent.alpha.episodes` (simulated episodes, :class:`Halving`, :class:`Racing`),
:mod:`~agent.alpha.tables` (:class:`TablesSweep`), :mod:`~agent.alpha.exact` (:func:`exact_sweep`) and
:mod:`~agent.alpha.sweep` (:func:`select_alpha`, which picks among them).
"""

from agent.alpha.config import (
    DEFAULT_GRID,
    DEFAULT_MAX_EPISODES,
    DEFAULT_TOLERANCE,
    EXACT_TIE,
    JACKKNIFE_GROUPS,
    MIN_SEARCHES,
    PRESET_FIELDS,
    ROUND_SEARCHES,
    SCORES,
    SEARCH_TOTAL,
    SWEEP_ITERATIONS,
    SWEEP_KEYS,
    TABLES_Z,
    TIE_RULES,
    SweepConfig,
    SweepResult,
    check_racing,
    check_score,
    preset_of,
)
from agent.alpha.episodes import (
    EpisodeSweep,
    Halving,
    OneRound,
    Racing,
    mixed_actions,
    not_worse,
    play,
    play_together,
    pruning,
)
from agent.alpha.exact import exact_policy, exact_sweep, seed_free_from
from agent.alpha.sweep import select_alpha
from agent.alpha.tables import TablesSweep, _plateau_pick, reachable

__all__ = ["DEFAULT_GRID", "DEFAULT_MAX_EPISODES", "DEFAULT_TOLERANCE", "EXACT_TIE", "JACKKNIFE_GROUPS",
           "MIN_SEARCHES", "PRESET_FIELDS", "ROUND_SEARCHES", "SCORES", "SEARCH_TOTAL", "SWEEP_ITERATIONS",
           "SWEEP_KEYS", "TABLES_Z", "TIE_RULES", "EpisodeSweep", "Halving", "OneRound", "Racing", "SweepConfig",
           "SweepResult", "TablesSweep", "_plateau_pick", "check_racing", "check_score", "exact_policy",
           "exact_sweep", "mixed_actions", "not_worse", "play", "play_together", "preset_of", "pruning",
           "reachable", "seed_free_from", "select_alpha"]
