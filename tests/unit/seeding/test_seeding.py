"""``seed_words`` is numpy's ``SeedSequence`` hash, computed without building a ``SeedSequence``."""

from __future__ import annotations

import numpy as np
import pytest

from agent.seeding import seed_words


def numpy_seed(*words: int) -> int:
    return int(np.random.SeedSequence(list(words)).generate_state(1)[0])


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 8])
def test_equals_numpy_for_words_of_every_count(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(200):
        high = 2**32 if rng.random() < 0.5 else 100
        words = [int(w) for w in rng.integers(0, high, n)]
        assert seed_words(*words) == numpy_seed(*words), words


def test_edge_words_and_numpy_ints() -> None:
    for words in ([0], [0, 0, 0], [2**32 - 1] * 3, [1, 2**32 - 1, 0, 7, 9]):
        assert seed_words(*words) == numpy_seed(*words)
    assert seed_words(np.int64(3), np.uint32(5), 7) == numpy_seed(3, 5, 7)


def test_words_numpy_splits_go_to_numpy() -> None:
    assert seed_words(2**40 + 5, 3) == numpy_seed(2**40 + 5, 3)
    with pytest.raises(ValueError):
        seed_words(-1, 2)


def test_one_decision_seed_sweep_seed_and_params_key() -> None:
    from agent.envs import make_params
    from agent.seeding import decision_seed, params_key, sweep_seed

    assert decision_seed(3, 4, 5) == numpy_seed(3, 4, 5) and decision_seed(3, 4, 5) != decision_seed(3, 5, 4)
    lake = make_params("frozenlake", {"p": "0.8"})
    as_dict = lake.to_dict()
    shuffled = dict(reversed(list(as_dict.items())))
    assert params_key(lake) == params_key(as_dict) == params_key(shuffled)  # the order of fields does not matter
    assert params_key(lake) != params_key(make_params("frozenlake", {"p": "0.5"}))
    assert sweep_seed(7, lake) == sweep_seed(7, shuffled) != sweep_seed(8, lake)
    assert 0 <= sweep_seed(2**40, lake) < 2**32
