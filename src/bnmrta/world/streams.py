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
from typing import Any, cast

import numpy as np
from mypy_extensions import mypyc_attr
from numpy.random.bit_generator import ISeedSequence

#: The most streams' seed sequences `Streams.get` keeps for the process (`_SEEDS`).
MAX_SEEDS = 4096


def _words(part: str) -> tuple[int, int]:
    """Two 32-bit words of a name part's SHA-256 (a stable hash: Python's own is salted)."""
    digest = hashlib.sha256(part.encode("utf-8")).digest()
    return int.from_bytes(digest[:4], "little"), int.from_bytes(digest[4:8], "little")


@mypyc_attr(native_class=False)
class _Seed(ISeedSequence):
    """A stream's `SeedSequence` with the states it generated kept: the same words for the
    same request, as the sequence itself gives (its pool never changes), without mixing
    them again. Why: a campaign worker runs one mission and seed under several policies,
    each run making the same few dozen streams, and deriving a stream's state costs ten
    times what making its generator from the state does. (A Python class in the compiled
    build too: a compiled class cannot derive from numpy's `ISeedSequence`.)"""

    def __init__(self, seq: np.random.SeedSequence) -> None:
        self.seq = seq
        self._states: dict[tuple[int, Any], np.ndarray[Any, Any]] = {}

    def generate_state(self, n_words: int, dtype: Any = np.uint32) -> np.ndarray[Any, Any]:
        key = (n_words, np.dtype(dtype))
        state = self._states.get(key)
        if state is None:
            state = self._states[key] = self.seq.generate_state(n_words, dtype)
            state.flags.writeable = False
        return state.copy()


#: every stream's seed by seed and name, for the process (`_Seed`)
_SEEDS: dict[tuple[int, tuple[str, ...]], _Seed] = {}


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
            seed = _SEEDS.get((self.seed, name))
            if seed is None:
                if len(_SEEDS) >= MAX_SEEDS:
                    _SEEDS.clear()
                key = tuple(w for part in name for w in _words(part))
                seed = _SEEDS[(self.seed, name)] = _Seed(
                    np.random.SeedSequence(self.seed, spawn_key=key))
            # numpy's bit generators take any `ISeedSequence` ("BitGenerator implementations
            # should treat any object that adheres to this interface as a seed sequence"),
            # though its stubs name `SeedSequence` only
            g = self._gens[name] = np.random.Generator(
                np.random.PCG64(cast(np.random.SeedSequence, seed)))
        return g
