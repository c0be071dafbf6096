"""Polynomial regression of one parameter on speed, with automatic choice of the degree.

Fits are least squares in a Legendre basis on speed mapped to [-1, 1] (well conditioned up to
high degree) and are exported as plain ascending powers of speed in m/s, like the paper's Fig. 5.

Degree selection (``select_degree``):

* ``'cv'`` (default): repeated k-fold cross-validation of the mean squared error for every
  candidate degree, then the *one-standard-error rule*: the smallest degree whose CV error is
  within one standard error of the best degree's. This prefers the simplest curve that the data
  cannot tell apart from the best one, which is what keeps a controller from following noise.
* ``'aicc'``: the corrected Akaike information criterion of the full-data fit,
  ``n ln(RSS/n) + 2k + 2k(k+1)/(n-k-1)`` with ``k = degree + 1``; the lowest wins.

A requested degree above ``n_points - 1`` is capped (with a logged warning) so that every fit is
determined.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Legendre, Polynomial
from scipy import stats

LOG = logging.getLogger(__name__)

#: Highest degree ``select_degree`` tries by default (the paper's highest is 9).
DEFAULT_MAX_DEGREE = 10


@dataclass(frozen=True)
class PolyFit:
    """A least-squares polynomial fit ``y = f(x)`` and its quality.

    Attributes
    ----------
    degree : int
        Degree actually fitted (after capping).
    requested_degree : int
        Degree asked for.
    legendre : numpy.polynomial.Legendre
        The fit in the well-conditioned basis (domain = fitted x range).
    r2 : float
        Coefficient of determination on the fitted data (NaN when y is constant).
    rmse : float
        Root-mean-square residual on the fitted data.
    cv_rmse : float
        Cross-validated RMSE (NaN when too few points to cross-validate).
    n_points : int
        Number of data points.
    sigma : float
        Residual standard deviation ``sqrt(RSS / (n - p))`` (NaN when n <= p).
    covariance : numpy.ndarray
        Covariance of the Legendre coefficients (NaN-filled when undefined).
    """

    degree: int
    requested_degree: int
    legendre: Legendre
    r2: float
    rmse: float
    cv_rmse: float
    n_points: int
    sigma: float
    covariance: np.ndarray

    @property
    def power_coefficients(self) -> np.ndarray:
        """Coefficients in plain ascending powers of x (length ``degree + 1``)."""
        poly = self.legendre.convert(kind=Polynomial, domain=[-1.0, 1.0], window=[-1.0, 1.0])
        coef = np.zeros(self.degree + 1)
        coef[:len(poly.coef)] = poly.coef
        return coef

    def __call__(self, x: np.ndarray | float) -> np.ndarray:
        """Evaluate the fit (Legendre basis) at ``x``."""
        return np.asarray(self.legendre(np.asarray(x, dtype=np.float64)))

    def band(self, x: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Pointwise confidence band of the mean curve at ``x`` (``level`` two-sided).

        Returns ``(lower, upper)``; both equal the curve when the band is undefined.
        """
        x = np.asarray(x, dtype=np.float64)
        y = self(x)
        dof = self.n_points - (self.degree + 1)
        if dof <= 0 or not np.all(np.isfinite(self.covariance)):
            return y, y
        basis = _basis(x, self.legendre.domain, self.degree)
        var = np.einsum('ij,jk,ik->i', basis, self.covariance, basis)
        half = stats.t.ppf(0.5 + level / 2.0, dof) * np.sqrt(np.maximum(var, 0.0))
        return y - half, y + half


def cap_degree(degree: int, n_points: int, label: str = '') -> int:
    """Return ``min(degree, n_points - 1)``, logging a warning when it caps."""
    if n_points < 1:
        raise ValueError(f'{label or "fit"}: no data points to fit')
    if degree < 0:
        raise ValueError(f'{label or "fit"}: degree must be >= 0, got {degree}')
    if degree > n_points - 1:
        LOG.warning('%s: degree %d needs at least %d points, only %d: capped to degree %d',
                    label or 'fit', degree, degree + 1, n_points, n_points - 1)
        return n_points - 1
    return degree


def fit_polynomial(x: np.ndarray, y: np.ndarray, degree: int, label: str = '',
                   cv_folds: int = 5, cv_repeats: int = 3, seed: int = 0) -> PolyFit:
    """Least-squares fit of ``y`` on ``x`` with ``degree`` (capped to ``n - 1``).

    Parameters
    ----------
    x, y : numpy.ndarray
        Data, same length; non-finite pairs are dropped.
    degree : int
        Requested degree.
    label : str
        Name used in log messages.
    cv_folds, cv_repeats, seed : int
        Cross-validation set-up used for ``cv_rmse``.
    """
    x, y = _clean(x, y)
    n = x.size
    used = cap_degree(degree, n, label)
    domain = _domain(x)
    coef, cov, rss = _lstsq(x, y, used, domain)
    legendre = Legendre(coef, domain=domain)
    resid_tss = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - rss / resid_tss if resid_tss > 0.0 else math.nan
    dof = n - (used + 1)
    sigma = math.sqrt(rss / dof) if dof > 0 else math.nan
    cv = cv_mse(x, y, used, folds=cv_folds, repeats=cv_repeats, seed=seed)
    cv_rmse = math.sqrt(float(np.mean(cv))) if cv.size else math.nan
    return PolyFit(degree=used, requested_degree=int(degree), legendre=legendre, r2=r2,
                   rmse=math.sqrt(rss / n), cv_rmse=cv_rmse, n_points=n, sigma=sigma,
                   covariance=cov)


def cv_mse(x: np.ndarray, y: np.ndarray, degree: int, folds: int = 5, repeats: int = 3,
           seed: int = 0) -> np.ndarray:
    """Held-out mean squared error of each fold of repeated k-fold CV (empty if impossible).

    Folds are random (the same for every degree given ``seed``); the fold count is reduced to
    keep at least ``degree + 1`` training points, down to leave-one-out.
    """
    x, y = _clean(x, y)
    n = x.size
    k = min(folds, n)
    # Each training set has n - ceil(n / k) points; it needs at least degree + 1.
    while k >= 2 and n - math.ceil(n / k) < degree + 1:
        k += 1
        if k > n:
            return np.array([])
    if k < 2:
        return np.array([])
    rng = np.random.default_rng(seed)
    errors = []
    for _ in range(repeats if k < n else 1):
        order = rng.permutation(n)
        for held in np.array_split(order, k):
            train = np.setdiff1d(order, held, assume_unique=True)
            domain = _domain(x[train])
            coef, _, _ = _lstsq(x[train], y[train], degree, domain)
            pred = Legendre(coef, domain=domain)(x[held])
            errors.append(float(np.mean((pred - y[held]) ** 2)))
    return np.asarray(errors)


@dataclass(frozen=True)
class DegreeSelection:
    """The outcome of ``select_degree``: the chosen degree and the score of every candidate."""

    degree: int
    method: str
    degrees: tuple[int, ...]
    scores: tuple[float, ...]
    score_se: tuple[float, ...]


def select_degree(x: np.ndarray, y: np.ndarray, method: str = 'cv',
                  max_degree: int = DEFAULT_MAX_DEGREE, label: str = '', folds: int = 5,
                  repeats: int = 3, seed: int = 0) -> DegreeSelection:
    """Choose a polynomial degree for ``y(x)`` by CV + one-standard-error rule, or by AICc.

    Candidate degrees run from 0 to ``max_degree``, capped so that each is determined (and, for
    CV, can be cross-validated). With a single point the answer is degree 0.
    """
    if method not in ('cv', 'aicc'):
        raise ValueError(f"selection method must be 'cv' or 'aicc', got {method!r}")
    x, y = _clean(x, y)
    n = x.size
    top = min(max_degree, n - 1)
    if n < 3:
        return DegreeSelection(0, method, (0,), (math.nan,), (math.nan,))
    if method == 'aicc':
        degrees, scores = [], []
        for d in range(top + 1):
            k = d + 2  # coefficients and the noise variance
            if n - k - 1 <= 0:
                break
            _, _, rss = _lstsq(x, y, d, _domain(x))
            rss = max(rss, 1e-300 * n)
            scores.append(n * math.log(rss / n) + 2 * k + 2 * k * (k + 1) / (n - k - 1))
            degrees.append(d)
        best = degrees[int(np.argmin(scores))]
        return DegreeSelection(best, method, tuple(degrees), tuple(scores),
                               tuple(math.nan for _ in scores))
    degrees, means, ses = [], [], []
    for d in range(top + 1):
        errs = cv_mse(x, y, d, folds=folds, repeats=repeats, seed=seed)
        if errs.size == 0:
            break
        degrees.append(d)
        means.append(float(np.mean(errs)))
        ses.append(float(np.std(errs, ddof=1) / math.sqrt(errs.size)) if errs.size > 1
                   else 0.0)
    if not degrees:
        return DegreeSelection(0, method, (0,), (math.nan,), (math.nan,))
    i_best = int(np.argmin(means))
    threshold = means[i_best] + ses[i_best]
    chosen = next(d for d, m in zip(degrees, means, strict=True) if m <= threshold)
    return DegreeSelection(chosen, method, tuple(degrees), tuple(means), tuple(ses))


def _clean(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    if x.shape != y.shape:
        raise ValueError(f'x and y differ in length: {x.size} vs {y.size}')
    keep = np.isfinite(x) & np.isfinite(y)
    return x[keep], y[keep]


def _domain(x: np.ndarray) -> np.ndarray:
    lo, hi = float(np.min(x)), float(np.max(x))
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        lo, hi = lo - 0.5, hi + 0.5
    return np.array([lo, hi])


def _basis(x: np.ndarray, domain: np.ndarray, degree: int) -> np.ndarray:
    t = (2.0 * np.asarray(x) - (domain[0] + domain[1])) / (domain[1] - domain[0])
    return np.polynomial.legendre.legvander(t, degree)


def _lstsq(x: np.ndarray, y: np.ndarray, degree: int,
           domain: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Return (Legendre coefficients, their covariance, residual sum of squares)."""
    basis = _basis(x, domain, degree)
    coef, _, rank, _ = np.linalg.lstsq(basis, y, rcond=None)
    rss = float(np.sum((basis @ coef - y) ** 2))
    dof = x.size - (degree + 1)
    if dof > 0 and rank == degree + 1:
        cov = np.linalg.pinv(basis.T @ basis) * (rss / dof)
    else:
        cov = np.full((degree + 1, degree + 1), np.nan)
    return coef, cov, rss
