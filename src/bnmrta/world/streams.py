"""Named random streams derived from one seed: the simulated world's common random numbers.

Every random mechanism of the world draws from its own stream, named by the mechanism and what
it concerns (``use/R1/camera``: the uses of R1's camera), derived from the mission's seed with
`numpy.random.SeedSequence`. A stream's numbers depend only on the seed and its name, never on
which other streams exist or how often they were drawn from, so two runs of one mission under
two policies see the same world: R1's third camera use gets the same number in both, whatever
the other robots did meanwhile (common random numbers, so differences between policies are
paired).

>>> a, b = Streams(7), Streams(7)
>>> x = a.get("use", "R1", "camera").random()
>>> _ = b.get("use", "R2", "camera").random()       # another stream first: no effect
>>> x == b.get("use", "R1", "camera").random()
True
"""

from __future__ import annotations

import hashlib

import numpy as np


def _words(part: str) -> tuple[int, int]:
    """Two 32-bit words of a name part's SHA-256 (a stable hash: Python's own is salted)."""
    digest = hashlib.sha256(part.encode("utf-8")).digest()
    return int.from_bytes(digest[:4], "little"), int.from_bytes(digest[4:8], "little")


class Streams:
    """A generator per name, each from `SeedSequence(seed, spawn_key=hash of the name)`."""

    def __init__(self, seed: int) -> None:
        if seed < 0:
            raise ValueError(f"a seed must be >= 0, not {seed}")
        self.seed = int(seed)
        self._gens: dict[tuple[str, ...], np.random.Generator] = {}

    def get(self, *name: str) -> np.random.Generator:
        """The stream called `name` (created on first use, then the same object)."""
        g = self._gens.get(name)
        if g is None:
            key = tuple(w for part in name for w in _words(part))
            seq = np.random.SeedSequence(self.seed, spawn_key=key)
            g = self._gens[name] = np.random.Generator(np.random.PCG64(seq))
        return g
