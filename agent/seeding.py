"""Seeds derived from integers: ``seed_words(a, b, c)`` is ``SeedSequence([a, b, c]).generate_state(1)[0]``.

Every seed of an episode or a decision comes from numpy's ``SeedSequence`` hash of a few integers
(the run's seed, the episode, the step). Building a ``SeedSequence`` costs 10–25 µs, a tenth of a
20-iteration CartPole decision, so :func:`seed_words` computes the same hash (numpy's
``mix_entropy`` and ``generate_state``) in compiled code in 1–2 µs. Words outside
``[0, 2**32)`` go to numpy itself, so the value is numpy's for every input.
"""

from __future__ import annotations

import functools
import hashlib
import json
from typing import Any

import numpy as np
from numba import njit

_MASK = np.uint64(0xFFFFFFFF)
_SHIFT = np.uint64(16)
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_L = np.uint64(0xCA01F9DD)
_MIX_R = np.uint64(0x4973F715)
_POOL = 4
_WORD = 1 << 32


@njit(cache=True)
def _first_word(words):  # pragma: no cover - compiled
    """numpy's pool of 4 words mixed from ``words`` (uint32 values in a tuple), then its first output word."""
    pool = np.zeros(_POOL, np.uint64)
    h = _INIT_A
    n = len(words)
    for i in range(_POOL):
        v = np.uint64(words[i]) if i < n else np.uint64(0)
        v ^= h
        h = (h * _MULT_A) & _MASK
        v = (v * h) & _MASK
        pool[i] = v ^ (v >> _SHIFT)
    for src in range(_POOL + max(n - _POOL, 0)):
        for dst in range(_POOL):
            if src < _POOL and src == dst:
                continue
            v = pool[src] if src < _POOL else np.uint64(words[src])
            v ^= h
            h = (h * _MULT_A) & _MASK
            v = (v * h) & _MASK
            v ^= v >> _SHIFT
            r = (_MIX_L * pool[dst] - _MIX_R * v) & _MASK
            pool[dst] = r ^ (r >> _SHIFT)
    v = (pool[0] ^ _INIT_B) & _MASK
    v = (v * ((_INIT_B * _MULT_B) & _MASK)) & _MASK
    return v ^ (v >> _SHIFT)


def seed_words(*words: int) -> int:
    """``int(np.random.SeedSequence(list(words)).generate_state(1)[0])``, fast for words in [0, 2**32)."""
    ints = tuple(map(int, words))
    if ints and min(ints) >= 0 and max(ints) < _WORD:
        return int(_first_word(ints))
    return int(np.random.SeedSequence(list(ints)).generate_state(1)[0])


__all__ = ["seed_words"]


def params_key(params: Any) -> str:
    """The canonical text of params (their ``to_dict()`` form, or that mapping itself): equal params give equal
    keys whatever the order of their fields. What the α chosen per params, the stale Q per problem and the
    sweep seed are keyed by."""
    if hasattr(params, "to_dict"):
        try:
            return _params_key_of(params)
        except TypeError:  # params that do not hash
            pass
    return _params_text(params)


def _params_text(params: Any) -> str:
    data = params.to_dict() if hasattr(params, "to_dict") else params
    return json.dumps(data, sort_keys=True, default=str)


@functools.lru_cache(maxsize=1024)
def _params_key_of(params: Any) -> str:
    """:func:`params_key` of hashable params, kept: the NS-Gym agent asks for it at every step."""
    return _params_text(params)


def decision_seed(seed: int, episode: int, step: int) -> int:
    """The search seed of the decision at ``step`` of ``episode`` in a run seeded ``seed``, for every entry point
    (evaluate, bench, the daemon, the NS-Gym agent): the same state of the same run is searched with the same
    random numbers, so a run can be repeated and a recording re-decided."""
    return seed_words(seed, episode, step)


def sweep_seed(seed: int, params: Any) -> int:
    """The α sweep's seed for ``params`` in a run seeded ``seed``: from the values themselves
    (:func:`params_key`), not from when or in which order they arrived, so two runs (or a restarted agent)
    given the same change sweep the same episodes and choose the same α."""
    digest = hashlib.sha256(params_key(params).encode()).digest()
    words = [int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4)]
    return seed_words(seed & 0xFFFFFFFF, *words)
