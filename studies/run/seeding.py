"""Where every random draw of a study comes from: `numpy.random.SeedSequence(seed, spawn_key=key)`.

A key is `(participant index, stream, ...)`, what nested `SeedSequence(seed).spawn()` calls produce, so
a draw depends only on the study's seed and its key, never on how many participants or phases there are
or on the order in which they run. The streams are named here once; their numbers are part of every
seeded result (change one and `dyad run` gives other numbers for the same seed).

| key | what draws from it |
|---|---|
| `(i, SCHEDULE)` | participant i's schedule: group, simulated profile, phase order (`studies.protocols.schedule`) |
| `(i, PLACEMENT, p, e)` | the object placements of episode e of protocol phase p (`studies.protocols.schedule`) |
| `(i, PLACEMENT, p, e0, 1 + j)` | the shuffled order of a blocked mixture's block from episode e0, placement j |
| `(i, EPISODE, k)` | the world reset of the participant's k-th scheduled episode (`studies.run.session`) |
| `(i, LEARNER)` | the learner the participant's chain starts with (a fresh learner for slot i) |
| `(i, PARTICIPANT)` | a simulated participant's own choices (`studies.participants.profiles`) |
"""

from __future__ import annotations

import numpy as np

SCHEDULE = 0
PLACEMENT = 1
EPISODE = 7
LEARNER = 8
PARTICIPANT = 9


def rng(seed: int, *key: int) -> np.random.Generator:
    """The generator of stream `key` of a study seeded with `seed`."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


def learner_rng(seed: int, participant: int) -> np.random.Generator:
    """The generator a fresh learner for participant slot `participant` is made with."""
    return rng(seed, participant, LEARNER)


def participant_rng(seed: int, participant: int) -> np.random.Generator:
    """The generator of the simulated participant in slot `participant`."""
    return rng(seed, participant, PARTICIPANT)


def episode_rng(seed: int, participant: int, episode: int) -> np.random.Generator:
    """The generator of the world reset of the participant's `episode`-th scheduled episode."""
    return rng(seed, participant, EPISODE, episode)
