"""Deterministic pseudo-random numbers: reproducible bakes, bit for bit.

Everything random in a bake is a hash of a stable key (a texel id, a seed),
never a global generator, so results do not depend on chunking, threads or
the order of work.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def hash_uniform(keys: np.ndarray, stream: int = 0) -> np.ndarray:
    """Uniform floats in [0, 1), one per key: splitmix64 of ``keys`` in ``stream``.

    Parameters
    ----------
    keys : (...) integer array
    stream : int
        Independent streams for the same keys (e.g. the seed, or 2 * seed + 1
        for a second coordinate).
    """
    with np.errstate(over="ignore"):  # wrap-around is the point of the hash
        z = np.asarray(keys).astype(np.uint64) + _GOLDEN * np.uint64(stream + 1)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def hammersley(n: int) -> np.ndarray:
    """(n, 2) Hammersley points in [0, 1)^2: stratified in both coordinates.

    The second coordinate is the base-2 radical inverse of the index (its 32
    bits reversed), the first the index itself, centred in its stratum.
    """
    i = np.arange(n, dtype=np.uint64)
    bits = ((i << np.uint64(16)) | (i >> np.uint64(16))) & np.uint64(0xFFFFFFFF)
    for shift, mask in ((1, 0x55555555), (2, 0x33333333), (4, 0x0F0F0F0F), (8, 0x00FF00FF)):
        s, m = np.uint64(shift), np.uint64(mask)
        bits = ((bits & m) << s) | ((bits >> s) & m)  # swap neighbouring groups of bits
    return np.column_stack([(i.astype(np.float64) + 0.5) / n, bits.astype(np.float64) / 2.0**32])
