"""How the batched fits compare with scikit-learn's: section (c) of the benchmark.

Per sample set, the BIC of each fitter's mixture (:func:`~pipeline.model.mixture.bic`
on the set itself, for both); per action pair, the largest difference between the 13
fuzzy Allen degrees (:func:`~pipeline.model.relations.fuzzy.allen_degrees_of`) of its four
mixtures from either fitter. The figures and their bars are those of issue 5, item 2,
and of ``tests/model/test_batched_mixture.py``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from instruments import peak_kib
from pipeline.io.keypoints import read_keypoints
from pipeline.model.apkm import PairModel
from pipeline.model.evaluation.learning import Prepared, prepare
from pipeline.model.mixture import Mixture, MixtureConfig, bic, fit_each
from pipeline.model.relations.allen import KEYPOINTS
from pipeline.model.relations.fuzzy import allen_degrees_of
from pipeline.model.timebase import NS_PER_S
from pipeline.stages.fit import DEFAULT_IGNORE, learning_observations

__all__ = [
    "BARS",
    "LABELLED",
    "LABELLED_DRAWS",
    "QUICK_LABELLED_DRAWS",
    "Compared",
    "fit_chunk",
    "labelled",
    "random_sets",
]

FloatArray = NDArray[np.float64]
Pair = tuple[str, str]

BARS: Final[dict[str, float]] = {
    "bic_rtol": 1e-6,  # "no worse": ours <= theirs + 1e-6 |theirs|, as the test says
    "bic_no_worse": 0.95,  # of the sets
    "mean_bic_difference": 0.0,  # at most
    "degree_gap": 0.02,  # "close": every degree within this
    "degrees_close": 0.99,  # of the pairs
}
FRAME: Final = 1 / 30  # s, the labels' frame grid
# Human-like labels, beyond the clean benchmarks: annotation noise rounded to frames
# (`make noisy`, two of its four levels: about 4,400 sets a draw as it is) and a
# repeated action learned as its occurrences (stirring, `--occurrences`), whose sets
# mix tied frame values.
LABELLED: Final = (
    *(
        f"noisy/{task}_sigma{sigma}"
        for task in ("motor_disassembly", "muesli", "pouring")
        for sigma in ("0.1", "0.3")
    ),
    "stirring+occurrences",
)
LABELLED_DRAWS: Final = (3, 13, 55)  # first n demonstrations of each
QUICK_LABELLED_DRAWS: Final = (3,)


@dataclass(frozen=True, slots=True)
class Compared:
    """Sets fitted by both fitters.

    Attributes:
        ours, theirs: (S,) each set's BIC under the batched and scikit-learn's mixture.
        gaps: (P,) per pair, the largest |difference| of its 13 Allen degrees.
    """

    ours: FloatArray
    theirs: FloatArray
    gaps: FloatArray

    @classmethod
    def of_pairs(
        cls,
        pairs: Sequence[Pair],
        samples: Sequence[FloatArray],
        ours: Sequence[Sequence[Mixture]],
        theirs: Sequence[Sequence[Mixture]],
    ) -> Compared:
        """Compare pairs: ``samples[i]`` (4, m) in KEYPOINTS order, four mixtures each."""

        def degrees(fits: Sequence[Sequence[Mixture]]) -> FloatArray:
            return allen_degrees_of(
                [
                    PairModel.of(
                        *pair,
                        dict(zip(KEYPOINTS, sets, strict=True)),
                        dict(zip(KEYPOINTS, four, strict=True)),
                    )
                    for pair, sets, four in zip(pairs, samples, fits, strict=True)
                ]
            )

        gaps = np.abs(degrees(ours) - degrees(theirs)).max(axis=1, initial=0.0)
        loose = cls.of_sets(
            [x for sets in samples for x in sets],
            [m for four in ours for m in four],
            [m for four in theirs for m in four],
        )
        return cls(loose.ours, loose.theirs, gaps)

    @classmethod
    def of_sets(
        cls, sets: Sequence[FloatArray], ours: Sequence[Mixture], theirs: Sequence[Mixture]
    ) -> Compared:
        """Compare loose sets (no pairs, no degrees)."""
        ours_bic = np.array([bic(x, m) for x, m in zip(sets, ours, strict=True)])
        theirs_bic = np.array([bic(x, m) for x, m in zip(sets, theirs, strict=True)])
        return cls(ours_bic, theirs_bic, np.zeros(0))

    @classmethod
    def joined(cls, parts: Iterable[Compared]) -> Compared:
        """All of ``parts`` as one comparison."""
        parts = list(parts)
        return cls(
            np.concatenate([p.ours for p in parts]),
            np.concatenate([p.theirs for p in parts]),
            np.concatenate([p.gaps for p in parts]),
        )

    def figures(self) -> dict[str, Any]:
        """The issue's three figures (``degrees_close`` None without pairs), and counts."""
        no_worse = self.ours <= self.theirs + BARS["bic_rtol"] * np.abs(self.theirs)
        close = self.gaps < BARS["degree_gap"]
        return {
            "sets": len(self.ours),
            "pairs": len(self.gaps),
            "bic_no_worse": float(no_worse.mean()),
            "mean_bic_difference": float(np.mean(self.ours - self.theirs)),
            "degrees_close": float(close.mean()) if len(close) else None,
        }


def random_sets(rng: np.random.Generator, count: int) -> list[FloatArray]:
    """Seeded multimodal sets: 1..5 components of mixed widths, half on a frame grid.

    The generator of ``tests/model/test_batched_mixture.py``.
    """
    sets = []
    for i in range(count):
        k = int(rng.integers(1, 6))
        n = int(rng.choice([3, 8, 20, 60, 150]))
        means = rng.uniform(-15.0, 15.0, k)
        stds = rng.choice([0.01, 0.05, 0.3, 1.5], k)
        which = rng.choice(k, n, p=rng.dirichlet(np.ones(k)))
        x = rng.normal(means[which], stds[which])
        sets.append(np.round(x / FRAME) * FRAME if i % 2 else x)
    return sets


def fit_chunk(config: MixtureConfig, sets: Sequence[FloatArray]) -> tuple[list[Mixture], int]:
    """scikit-learn's fits of ``sets`` (in a worker), and the worker's peak memory (KiB)."""
    return fit_each(sets, config), peak_kib()


def labelled(name: str, build: Path) -> Prepared:
    """The observations of a :data:`LABELLED` source, as ``fit`` and ``evaluate`` learn them.

    ``name`` is a folder of ``build`` holding ``keypoints.parquet``, with ``+occurrences``
    for a repeated action's occurrences (``--occurrences``).

    Raises:
        InputError: The table is missing or invalid.
    """
    folder, _, how = name.partition("+")
    table = learning_observations(
        read_keypoints(build / folder / "keypoints.parquet"),
        DEFAULT_IGNORE,
        occurrences=how == "occurrences",
    )
    # As fit_table: times from each demonstration's first start, in integer ns first.
    origin = table.groupby("demo_id")["start_ns"].transform("min")
    start = ((table["start_ns"] - origin).to_numpy(np.int64) / NS_PER_S).astype(np.float64)
    end = ((table["end_ns"] - origin).to_numpy(np.int64) / NS_PER_S).astype(np.float64)
    return prepare(
        table["demo_id"].astype(str).tolist(), table["action"].astype(str).tolist(), start, end
    )
