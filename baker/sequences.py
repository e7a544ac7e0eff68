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
    """(n, 2) Hammersley points in [0, 1)^2: stratified in both coordinates."""
    i = np.arange(n, dtype=np.uint64)
    bits = i.copy()
    bits = ((bits << np.uint64(16)) | (bits >> np.uint64(16))) & np.uint64(0xFFFFFFFF)
    bits = ((bits & np.uint64(0x55555555)) << np.uint64(1)) | ((bits & np.uint64(0xAAAAAAAA)) >> np.uint64(1))
    bits = ((bits & np.uint64(0x33333333)) << np.uint64(2)) | ((bits & np.uint64(0xCCCCCCCC)) >> np.uint64(2))
    bits = ((bits & np.uint64(0x0F0F0F0F)) << np.uint64(4)) | ((bits & np.uint64(0xF0F0F0F0)) >> np.uint64(4))
    bits = ((bits & np.uint64(0x00FF00FF)) << np.uint64(8)) | ((bits & np.uint64(0xFF00FF00)) >> np.uint64(8))
    return np.column_stack([(i.astype(np.float64) + 0.5) / n, bits.astype(np.float64) / 2.0**32])
