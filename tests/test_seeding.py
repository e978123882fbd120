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
