"""Gymnasium's per-env generators, made in bulk.

``gymnasium.utils.seeding.np_random(seed)`` is ``Generator(PCG64(SeedSequence(seed)))``: about 8 µs per generator,
of which ~6 µs are SeedSequence's hashing of the seed into PCG64's four 64-bit state words (numpy evaluates it word
by word in Python-level loops). :func:`np_randoms` computes those words for a batch of seeds as array operations
and hands each PCG64 its own, so a generator costs ~1 µs; the generators are the same (same bit generator, state
and stream: ``tests/test_seeding.py`` compares them with gymnasium's).

The hash is Melissa O'Neill's ``seed_seq_fe`` as numpy's ``SeedSequence`` implements it (pool of 4 32-bit words;
``numpy/random/bit_generator.pyx``; O'Neill, "Developing a seed_seq alternative", pcg-random.org, 2015): the seed's
32-bit words are hashed into the pool and mixed (``mix_entropy``), then the pool is hashed into the output words
(``generate_state``). Only seeds that are Python ints in [0, 2³²) (one entropy word, no spawn key) take the bulk
path; any other seed (None, larger ints, bad values) goes through gymnasium's own function, errors included.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from numpy.random.bit_generator import ISpawnableSeedSequence, SeedSequence

__all__ = ["np_randoms"]

# SeedSequence's constants (numpy/random/bit_generator.pyx)
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875  # the pool's hash (mix_entropy)
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED  # the output hash (generate_state)
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_XSHIFT = 16
_POOL = 4  # DEFAULT_POOL_SIZE
_M32 = 0xFFFFFFFF
_PCG64_WORDS = 4  # PCG64 seeds itself from generate_state(4, uint64): 128-bit state and increment
BULK_MIN = 8  # fewer seeds than this: one gymnasium call each (the array operations' fixed cost is ~60 µs)


def _hash_keys(init: int, mult: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(xor, mul) of n successive hashes: hash j xors the value with the running constant h_j, then multiplies
    it by h_{j+1} = h_j · mult (mod 2³²). The constants do not depend on the data."""
    h, xor, mul = init, [], []
    for _ in range(n):
        xor.append(h)
        h = (h * mult) & _M32
        mul.append(h)
    return np.array(xor, dtype=np.uint32), np.array(mul, dtype=np.uint32)


# mix_entropy with one entropy word: 4 hashes fill the pool, then each (source, destination) pair of distinct pool
# words takes one hash (sources in order, destinations in order within a source): 4 + 4·3 hashes in all
_A_XOR, _A_MUL = _hash_keys(_INIT_A, _MULT_A, _POOL + _POOL * (_POOL - 1))
_B_XOR, _B_MUL = _hash_keys(_INIT_B, _MULT_B, 2 * _PCG64_WORDS)
_MIX_L32, _MIX_R32 = np.uint32(_MIX_L), np.uint32(_MIX_R)


def _hashmix(v: np.ndarray, xor, mul) -> np.ndarray:
    v = (v ^ xor) * mul
    return v ^ (v >> np.uint32(_XSHIFT))


def _pcg64_words(seeds: np.ndarray) -> np.ndarray:
    """(n, 4) uint64: ``SeedSequence(s).generate_state(4, np.uint64)`` for each seed s in [0, 2³²) (uint32 array)."""
    n = seeds.shape[0]
    pool = np.empty((n, _POOL), dtype=np.uint32)
    pool[:, 0] = _hashmix(seeds, _A_XOR[0], _A_MUL[0])
    pool[:, 1:] = _hashmix(np.zeros(_POOL - 1, dtype=np.uint32), _A_XOR[1:_POOL], _A_MUL[1:_POOL])
    j = _POOL
    for src in range(_POOL):
        dst = [d for d in range(_POOL) if d != src]
        h = _hashmix(pool[:, src : src + 1], _A_XOR[j : j + 3], _A_MUL[j : j + 3])
        j += 3
        r = _MIX_L32 * pool[:, dst] - _MIX_R32 * h
        pool[:, dst] = r ^ (r >> np.uint32(_XSHIFT))
    out = _hashmix(np.tile(pool, (1, 2)), _B_XOR, _B_MUL)  # output word w reads pool word w mod 4
    return np.ascontiguousarray(out.astype("<u4").view("<u8").astype(np.uint64))


class _SeedWords(ISpawnableSeedSequence):
    """The seed sequence of a bulk-made generator: PCG64's state words precomputed for ``SeedSequence(seed)``;
    whatever else is asked of it (``entropy``, ``spawn``, ``generate_state`` of other sizes, pickling) is answered
    by ``SeedSequence(seed)`` itself, made on first use. It is an ``ISpawnableSeedSequence``, not a ``SeedSequence``:
    ``isinstance(g.bit_generator.seed_seq, SeedSequence)`` is False on a live bulk-made generator (True after a pickle
    round trip or a copy, which give the real one)."""

    __slots__ = ("_seed", "_words", "_seq")

    def __init__(self, seed: int, words: np.ndarray):
        self._seed, self._words, self._seq = seed, words, None

    def _sequence(self) -> SeedSequence:
        if self._seq is None:
            self._seq = SeedSequence(self._seed)
        return self._seq

    def generate_state(self, n_words, dtype=np.uint32):
        w = self._words
        if w is not None and n_words == _PCG64_WORDS and dtype is np.uint64:  # PCG64's own call, on construction
            self._words = None  # once: a later call is a user's, answered by SeedSequence(seed)
            return w
        return self._sequence().generate_state(n_words, dtype)

    def spawn(self, n_children):
        return self._sequence().spawn(n_children)

    def __getattr__(self, name):  # entropy, spawn_key, pool_size, n_children_spawned, pool, state
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self._sequence(), name)

    def __reduce__(self):  # a pickled or copied generator holds the real SeedSequence
        return self._sequence().__reduce__()

    def __repr__(self):
        return repr(self._sequence())


def np_randoms(seeds) -> list[np.random.Generator]:
    """``[gymnasium.utils.seeding.np_random(s)[0] for s in seeds]``, made in bulk where the seeds allow (see the
    module docstring): the same generators, in about an eighth of the time for a large batch."""
    seeds = list(seeds)
    bulk = [j for j, s in enumerate(seeds) if type(s) is int and 0 <= s <= _M32]
    if len(bulk) < BULK_MIN:
        return [seeding.np_random(s)[0] for s in seeds]
    out: list = [None] * len(seeds)
    words = _pcg64_words(np.array([seeds[j] for j in bulk], dtype=np.uint32))
    gen, pcg = np.random.Generator, np.random.PCG64
    for w, j in zip(words, bulk):
        out[j] = gen(pcg(_SeedWords(seeds[j], w)))
    if len(bulk) < len(seeds):
        for j, s in enumerate(seeds):
            if out[j] is None:
                out[j] = seeding.np_random(s)[0]
    return out
