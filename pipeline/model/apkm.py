"""The Action Pair Keypoint Model (APKM), the paper's "Aggregating Demonstration Data".

For every unordered pair of distinct actions {a1, a2} (a1 < a2 by id), the four sets of
keypoint differences of their observation pairs (:mod:`pipeline.model.differences`:
ss = s_j - s_k, se = s_j - e_k, es = e_j - s_k, ee = e_j - e_k, seconds, o_j an
observation of a1 and o_k one of a2). Each of the four sample sets gets a 1-D GMM
(:mod:`pipeline.model.mixture`). The APKM of (a2, a1) is the mirror of that of (a1, a2):
(ss, se, es, ee) of (a2, a1) = (-ss, -es, -se, -ee) of (a1, a2).

The samples stay in the model, aligned by observation pair (row i of each set comes
from the same two observations): the pure-symbolic baseline classifies them crisply.
The APKM method needs only their number and range (:attr:`PairModel.n`,
:attr:`PairModel.support`), which a model keeps apart from them: a model read back from
its files carries the samples as a mapping that loads them on first use
(:mod:`pipeline.io.apkm`), and inference by the APKM method never touches it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from functools import partial
from typing import Any, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from pipeline.defaults import Fitter
from pipeline.model.differences import keypoint_differences
from pipeline.model.mixture import BatchFitter, Mixture, MixtureConfig, fit_each
from pipeline.model.relations.allen import KEYPOINTS, Keypoints, mirror

_PAIRS_PER_BATCH = 64  # pairs per fitter call: large enough to batch, small for progress

__all__ = [
    "APKM",
    "DurationStats",
    "FitParameters",
    "KeypointSets",
    "Mapper",
    "MirroredSamples",
    "PairModel",
    "Support",
    "fit_apkm",
    "sample_support",
]


_T = TypeVar("_T")
_R = TypeVar("_R")


class Mapper(Protocol):
    """An ordered map, ``mapper(function, items) == [function(x) for x in items]``.

    It may run the calls anywhere (worker processes, a cluster: see
    :func:`pipeline.stages.parallel.parallel_map`), so ``function`` and the items must
    pickle. ``on_result(index, result)``, if given, is called in the caller's process as
    each result arrives, in any order. A Protocol rather than a ``Callable`` alias: the
    alias would fix the item and result types once per use, a mapper serves any.
    """

    def __call__(
        self,
        function: Callable[[_T], _R],
        items: Sequence[_T],
        /,
        on_result: Callable[[int, _R], None] | None = None,
    ) -> list[_R]:
        """Return ``[function(x) for x in items]``."""


def _serial_map(
    function: Callable[[_T], _R],
    items: Sequence[_T],
    /,
    on_result: Callable[[int, _R], None] | None = None,
) -> list[_R]:
    """The :class:`Mapper` that calls ``function`` here, one item after the other."""
    results = []
    for index, item in enumerate(items):
        results.append(result := function(item))
        if on_result is not None:
            on_result(index, result)
    return results


@dataclass(frozen=True, slots=True)
class DurationStats:
    """Durations (s) of one action's observations, and where and when it was observed.

    ``start`` is the mean start (s) from the first start of its demonstration and
    ``hands`` counts the observations per hand: the planner
    (:mod:`pipeline.model.planning.synchronise`) puts the action on the hand that did it
    most and orders a hand's actions by them.
    Both are ``None`` / empty in models fitted before they were recorded.
    """

    n: int
    mean: float
    std: float
    min: float
    max: float
    start: float | None = None
    hands: Mapping[str, int] = field(default_factory=dict)


Support = tuple[float, float]
"""The least and the greatest sample of a set (s); ``(-inf, inf)`` for an empty set."""


def sample_support(samples: Mapping[Keypoints, NDArray[np.float64]]) -> dict[Keypoints, Support]:
    """The support of each of the four sets: what inference cuts each GMM to."""
    return {k: _support(np.asarray(samples[k], dtype=np.float64)) for k in KEYPOINTS}


def _support(values: NDArray[np.float64]) -> Support:
    if not len(values):
        return -np.inf, np.inf
    return float(np.min(values)), float(np.max(values))


@dataclass(frozen=True, slots=True)
class PairModel:
    """The APKM of one ordered action pair.

    Attributes:
        a1, a2: The actions.
        samples: keypoints -> (m,) differences in seconds, aligned by observation pair.
            Only the baseline and the GMM pictures read them; a model read from its
            files loads them on first access (which may then raise the reader's error).
        mixtures: keypoints -> the GMM of those samples.
        n: Number of observation pairs, ``m``.
        support: keypoints -> the least and greatest of those samples.

    :meth:`of` derives ``n`` and ``support`` from the samples.
    """

    a1: str
    a2: str
    samples: Mapping[Keypoints, NDArray[np.float64]]
    mixtures: Mapping[Keypoints, Mixture]
    n: int
    support: Mapping[Keypoints, Support]

    @classmethod
    def of(
        cls,
        a1: str,
        a2: str,
        samples: Mapping[Keypoints, NDArray[np.float64]],
        mixtures: Mapping[Keypoints, Mixture],
    ) -> PairModel:
        """The model of (a1, a2) with samples in memory: ``n`` and ``support`` from them."""
        return cls(a1, a2, samples, mixtures, len(samples["ss"]), sample_support(samples))

    def mirrored(self) -> PairModel:
        """The APKM of (a2, a1): each set negated and moved to its mirrored keypoints.

        The samples are mirrored as they are read (:class:`MirroredSamples`), so that
        mirroring a model read from its files does not load them.
        """
        support = {}
        for k in KEYPOINTS:
            low, high = self.support[mirror(k)]
            support[k] = (-high, -low)
        return PairModel(
            self.a2,
            self.a1,
            MirroredSamples(self.samples),
            {k: _negated(self.mixtures[mirror(k)]) for k in KEYPOINTS},
            self.n,
            support,
        )


class KeypointSets(Mapping[Keypoints, NDArray[np.float64]]):
    """A pair's four sample sets, each found only when asked for (``__getitem__``).

    The base of the lazy mappings: the keys are always the four keypoints, so that
    iterating, counting or testing a key never reads a set.
    """

    __slots__ = ()

    def __getitem__(self, key: Keypoints) -> NDArray[np.float64]:
        """The set of ``key``."""
        raise NotImplementedError

    def __contains__(self, key: object) -> bool:
        """Whether ``key`` is one of the four keypoints (without reading a set)."""
        return key in KEYPOINTS

    def __iter__(self) -> Iterator[Keypoints]:
        """The four keypoints."""
        return iter(KEYPOINTS)

    def __len__(self) -> int:
        """Four."""
        return len(KEYPOINTS)


class MirroredSamples(KeypointSets):
    """The samples of (a2, a1), read off those of (a1, a2) key by key, when asked."""

    __slots__ = ("_samples",)

    def __init__(self, samples: Mapping[Keypoints, NDArray[np.float64]]) -> None:
        """Mirror ``samples``, the sets of (a1, a2)."""
        self._samples = samples

    def __getitem__(self, key: Keypoints) -> NDArray[np.float64]:
        """The set of ``key``: minus the set of its mirror."""
        if key not in KEYPOINTS:
            raise KeyError(key)
        return -self._samples[mirror(key)]


def _negated(m: Mixture) -> Mixture:
    order = np.argsort(-m.means, kind="stable")
    return Mixture(m.weights[order], -m.means[order], m.stds[order], m.n, m.bic, m.converged)


@dataclass(frozen=True, slots=True)
class FitParameters:
    """How an APKM was fitted: what ``apkm.json`` records as its parameters.

    Attributes:
        mixture: The GMMs' BIC sweep.
        ignore: Labels left out of the fit (filler labels such as ``idle``).
        fitter: ``batched`` (ours) or ``sklearn`` (the reference loop).
        resolution: Frame period (s) every label lies on, 0 for none
            (:func:`~pipeline.model.timebase.label_resolution`).
        occurrences: Whether repeated actions were learned as their occurrences.
    """

    mixture: MixtureConfig = field(default_factory=MixtureConfig)
    ignore: tuple[str, ...] = ()
    fitter: Fitter = "batched"
    resolution: float = 0.0
    occurrences: bool = False

    def as_dict(self) -> dict[str, Any]:
        """Plain values in the file's order; ``occurrences`` only when set, as files had it."""
        found: dict[str, Any] = {
            "mixture": asdict(self.mixture),
            "ignore": list(self.ignore),
            "fitter": self.fitter,
            "resolution": self.resolution,
        }
        if self.occurrences:
            found["occurrences"] = True
        return found

    @classmethod
    def of(cls, data: Mapping[str, Any]) -> FitParameters:
        """The parameters of a file's plain values (its schema checked).

        A key that files of older versions lack takes its default; a key this version
        does not know (the schema lets other versions add some) is not read.

        >>> FitParameters.of(FitParameters(ignore=("idle",)).as_dict()).ignore
        ('idle',)
        """
        default = cls()
        mixture = data.get("mixture")
        return cls(
            mixture=MixtureConfig(**mixture) if mixture is not None else default.mixture,
            ignore=tuple(data.get("ignore", default.ignore)),
            fitter=data.get("fitter", default.fitter),
            resolution=float(data.get("resolution", default.resolution)),
            occurrences=bool(data.get("occurrences", False)),
        )


@dataclass(frozen=True, slots=True)
class APKM:
    """Every action pair's model, and each action's duration statistics.

    ``pairs`` holds (a1, a2) with a1 < a2 only; :meth:`pair` returns either order.
    """

    actions: tuple[str, ...]
    pairs: Mapping[tuple[str, str], PairModel]
    durations: Mapping[str, DurationStats]
    parameters: FitParameters = field(default_factory=FitParameters)

    def pair(self, a1: str, a2: str) -> PairModel | None:
        """The model of (a1, a2) in that order, or ``None`` if they never co-occurred."""
        if a1 < a2:
            return self.pairs.get((a1, a2))
        model = self.pairs.get((a2, a1))
        return model.mirrored() if model is not None else None


def _fit_sets(
    fitter: BatchFitter, config: MixtureConfig, sets: Sequence[NDArray[np.float64]]
) -> list[Mixture]:
    """``fitter(sets, config)``: a module-level function, so that its partials pickle."""
    return fitter(sets, config)


def fit_apkm(  # noqa: PLR0913 - the four parallel columns of the observations
    demo: Sequence[str],
    action: Sequence[str],
    start: NDArray[np.float64],
    end: NDArray[np.float64],
    *,
    config: MixtureConfig | None = None,
    fitter: BatchFitter = fit_each,
    on_pair: Callable[[], None] | None = None,
    map: Mapper = _serial_map,  # noqa: A002 - the builtin it generalises
    hand: Sequence[str] | None = None,
) -> APKM:
    """Fit the APKM of a set of observations (arrays as in :func:`keypoint_differences`).

    ``start`` is measured from each demonstration's first start (the duration
    statistics average it); ``hand``, aligned with the other columns, gives the
    statistics their hand counts.

    ``fitter`` fits a batch of sample sets at once: scikit-learn one set after the other
    (:func:`~pipeline.model.mixture.fit_each`, the reference) or the batched EM of
    :mod:`pipeline.model.mixture.batched`. Pairs go to it in chunks of a fixed size, so
    that a batched fitter gains while ``on_pair`` (called after each pair, in the
    caller's process) still shows progress. ``map`` runs the chunks, here by default, or
    in parallel (:func:`pipeline.stages.parallel.parallel_map`; ``fitter`` must then
    pickle). The chunks do not depend on ``map``: a batched fitter's result depends on
    which sets share a batch, and the model is the same however the chunks are run.
    """
    config = config or MixtureConfig()
    differences = list(keypoint_differences(demo, action, start, end).items())
    chunks = [
        differences[first : first + _PAIRS_PER_BATCH]
        for first in range(0, len(differences), _PAIRS_PER_BATCH)
    ]

    def arrived(index: int, _: list[Mixture]) -> None:
        if on_pair is not None:
            for _pair in chunks[index]:
                on_pair()

    fitted = map(
        partial(_fit_sets, fitter, config),
        [[samples[key] for _, samples in chunk for key in KEYPOINTS] for chunk in chunks],
        on_result=arrived,
    )
    pairs = {}
    for chunk, mixtures in zip(chunks, fitted, strict=True):
        for i, ((a1, a2), samples) in enumerate(chunk):
            four = dict(zip(KEYPOINTS, mixtures[4 * i : 4 * i + 4], strict=True))
            pairs[(a1, a2)] = PairModel.of(a1, a2, samples, four)
    durations = {}
    actions = np.asarray(action)
    length = np.asarray(end, dtype=np.float64) - np.asarray(start, dtype=np.float64)
    starts = np.asarray(start, dtype=np.float64)
    hands = np.asarray(hand) if hand is not None else None
    for a in sorted(set(action)):
        mine = actions == a
        d = length[mine]
        counts: dict[str, int] = {}
        if hands is not None:
            names, n = np.unique(hands[mine], return_counts=True)
            counts = {str(h): int(c) for h, c in zip(names, n, strict=True)}
        durations[a] = DurationStats(
            int(d.size),
            float(d.mean()),
            float(d.std()),
            float(d.min()),
            float(d.max()),
            start=float(starts[mine].mean()),
            hands=counts,
        )
    return APKM(tuple(sorted(set(action))), pairs, durations, FitParameters(mixture=config))


def pair_count(actions: Iterable[str]) -> int:
    """Number of unordered pairs of distinct actions."""
    n = len(set(actions))
    return n * (n - 1) // 2
