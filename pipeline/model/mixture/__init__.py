"""One-dimensional Gaussian mixtures chosen by BIC: the GMMs of the APKM.

The paper models each set of keypoint differences of an action pair with a GMM whose
number of components N = 1 .. 10 minimises the Bayesian information criterion
(section "Aggregating Demonstration Data"). For a 1-D mixture with N components the
free parameters are N means, N variances and N - 1 weights, so

    BIC = -2 ln L + (3N - 1) ln n.

scikit-learn's :class:`~sklearn.mixture.GaussianMixture` is the reference fitter and sits
behind :func:`fit_mixture` alone (it is untyped). Its ``reg_covar`` adds a constant to
every variance; we set it to ``min_std**2``: with sklearn's default of 1e-6 s^2, BIC can
give every distinct sample of a small set its own 1 ms wide component, because the
likelihood of a near-zero-width component grows without bound. The floor follows the
labels' time resolution (see :data:`DEFAULT_MIN_STD`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from pipeline.defaults import DEFAULT_MIN_STD

__all__ = [
    "DEFAULT_MIN_STD",
    "BatchFitter",
    "Mixture",
    "MixtureConfig",
    "bic",
    "fit_each",
    "fit_mixture",
]


@dataclass(frozen=True, slots=True)
class MixtureConfig:
    """Parameters of the BIC sweep (estimator-style: parameters, no fitted state).

    Attributes:
        max_components: Largest N tried (the sweep is N = 1 .. min(this, distinct values)).
        min_std: Variance floor as a standard deviation (s), see the module docstring.
        tol: EM convergence threshold on the mean log-likelihood gain.
        max_iter: EM iterations per fit.
        seed: Seed of sklearn's k-means initialisation: fits are deterministic.
    """

    max_components: int = 10
    min_std: float = DEFAULT_MIN_STD
    tol: float = 1e-3
    max_iter: int = 100
    seed: int = 0


@dataclass(frozen=True, slots=True)
class Mixture:
    """A fitted 1-D Gaussian mixture, components sorted by mean.

    Attributes:
        weights: (k,), sum 1.
        means: (k,), seconds.
        stds: (k,), seconds, each >= the floor.
        n: Number of samples.
        bic: BIC of every N tried, index N - 1.
        converged: Whether EM converged for the chosen N.
    """

    weights: NDArray[np.float64]
    means: NDArray[np.float64]
    stds: NDArray[np.float64]
    n: int
    bic: tuple[float, ...] = field(default=())
    converged: bool = True

    @property
    def components(self) -> int:
        """The number of components k."""
        return len(self.weights)


def bic(samples: NDArray[np.float64], mixture: Mixture) -> float:
    """Return the BIC of ``mixture`` on ``samples`` (shape (n,), seconds).

    >>> m = Mixture(np.array([1.0]), np.array([0.0]), np.array([1.0]), 1)
    >>> round(bic(np.array([0.0]), m), 6)  # -2 ln N(0; 0, 1) + 2 ln 1
    1.837877
    """
    x = np.asarray(samples, dtype=np.float64)[:, None]
    z = (x - mixture.means[None, :]) / mixture.stds[None, :]
    log_p = -0.5 * z**2 - np.log(mixture.stds[None, :]) - 0.5 * math.log(2 * math.pi)
    log_l = float(np.sum(np.logaddexp.reduce(log_p + np.log(mixture.weights[None, :]), axis=1)))
    return -2.0 * log_l + (3 * mixture.components - 1) * math.log(len(x))


def _sorted(
    weights: NDArray[np.float64], means: NDArray[np.float64], stds: NDArray[np.float64]
) -> tuple[NDArray[np.float64], ...]:
    order = np.argsort(means, kind="stable")
    return weights[order], means[order], stds[order]


def fit_mixture(samples: NDArray[np.float64], config: MixtureConfig | None = None) -> Mixture:
    """Fit a 1-D GMM to ``samples`` (shape (n,), seconds), N chosen by least BIC.

    A set with one distinct value (scikit-learn refuses fewer than 2 samples, and one
    value has no spread to fit) gets one component at that value with the floor std.

    Raises:
        ValueError: ``samples`` is empty or holds a non-finite value.
    """
    # scikit-learn takes a second to import: only the reference fitter pays for it.
    from sklearn.exceptions import ConvergenceWarning  # noqa: PLC0415
    from sklearn.mixture import GaussianMixture  # noqa: PLC0415

    config = config or MixtureConfig()
    x = np.asarray(samples, dtype=np.float64).ravel()
    if x.size == 0 or not np.all(np.isfinite(x)):
        msg = "a mixture needs at least one sample, all finite"
        raise ValueError(msg)
    distinct = len(np.unique(x))
    if distinct == 1:
        single = Mixture(np.ones(1), x[:1].copy(), np.full(1, config.min_std), x.size)
        return Mixture(single.weights, single.means, single.stds, x.size, (bic(x, single),))
    best: Mixture | None = None
    scores: list[float] = []
    for n_components in range(1, min(config.max_components, distinct) + 1):
        # sklearn ships no annotations: this function is the one typed wrapper around it.
        model = GaussianMixture(  # type: ignore[no-untyped-call]
            n_components=n_components,
            covariance_type="spherical",
            reg_covar=config.min_std**2,
            tol=config.tol,
            max_iter=config.max_iter,
            random_state=config.seed,
        )
        with warnings.catch_warnings():
            # Non-convergence is recorded in the result, not printed.
            warnings.simplefilter("ignore", ConvergenceWarning)
            model.fit(x[:, None])  # type: ignore[no-untyped-call]
        weights, means, stds = _sorted(
            np.asarray(model.weights_, dtype=np.float64),
            np.asarray(model.means_, dtype=np.float64)[:, 0],
            np.sqrt(np.asarray(model.covariances_, dtype=np.float64)),
        )
        candidate = Mixture(weights, means, stds, x.size, (), bool(model.converged_))
        score = bic(x, candidate)
        scores.append(score)
        if best is None or score < min(scores[:-1]):
            best = candidate
    assert best is not None  # noqa: S101 - the loop runs at least once (distinct >= 2)
    return Mixture(best.weights, best.means, best.stds, x.size, tuple(scores), best.converged)


BatchFitter = Callable[[Sequence[NDArray[np.float64]], MixtureConfig], list[Mixture]]
"""Fits many sample sets at once: (sets, config) -> one Mixture per set, in order."""


def fit_each(sets: Sequence[NDArray[np.float64]], config: MixtureConfig) -> list[Mixture]:
    """Fit every set with :func:`fit_mixture`, one after the other (the reference)."""
    return [fit_mixture(samples, config) for samples in sets]
