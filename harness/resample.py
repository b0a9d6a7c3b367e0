"""Bootstrap intervals from a run's own rounds, shared by the regression gate
(harness/regress_verdict.py) and the paper's claims check (harness/claims.py).

Rounds are what is resampled: every point is measured once per round and the rounds are
interleaved, so load that comes and goes hits a round as a whole, and the frames of one round
are not independent of each other. A replicate draws rounds with replacement, the same round
positions for every point of a statistic (both sides of a ratio see the same draws, as they saw
the same load), and optionally the frames inside each drawn round.
"""
from __future__ import annotations

import numpy as np

CONFIDENCE = 0.95
BOOTSTRAP = 2000
ESTIMATORS = {"min": np.min, "median": np.median}


def resample(points: list, estimator: str = "median", frames: bool = True, n_boot: int = BOOTSTRAP,
             seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """points: per point its rounds (each a list of frame times); every point has the same number
    of rounds, paired by position (round k of each point was measured in the same pass).
    frames=True also resamples the frames inside each drawn round, which needs the same number of
    frames in every round (one protocol); frames=False reduces each round to its estimator first.
    Returns (estimates, shape (P,); replicates, shape (P, n_boot))."""
    f = ESTIMATORS[estimator]
    if not points:
        raise ValueError("no points to resample")
    n = len(points[0])
    if n == 0 or any(len(p) != n for p in points):
        raise ValueError(f"every point needs the same number of rounds (got {[len(p) for p in points]})")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, (n_boot, n))
    if frames:
        frames_per_round = {len(r) for p in points for r in p}
        if len(frames_per_round) != 1:
            raise ValueError(f"resampling frames needs the same number of frames in every round "
                             f"(got {sorted(frames_per_round)})")
        xs = [np.asarray(p, float) for p in points]
        shape = xs[0].shape
        # drawn after the rounds, so the rounds' draws match a frames=False call with the same seed
        jdx = rng.integers(0, shape[1], (n_boot, n, shape[1]))
        est = np.array([f(x) for x in xs])
        boot = np.stack([f(x[idx[:, :, None], jdx].reshape(n_boot, -1), axis=1) for x in xs])
    else:
        per_round = [np.array([f(np.asarray(r, float)) for r in p]) for p in points]
        est = np.array([f(v) for v in per_round])
        boot = np.stack([f(v[idx], axis=1) for v in per_round])
    return est, boot


def interval(value: float, replicates, confidence: float = CONFIDENCE) -> tuple[float, float, float]:
    """(value, lo, hi): the percentile interval of the replicates, widened to hold the estimate
    itself (with few rounds the replicates' quantiles can miss it)."""
    reps = np.asarray(replicates, float)
    reps = reps[np.isfinite(reps)]
    if not np.isfinite(value) or not len(reps):
        return float(value), float("nan"), float("nan")
    lo, hi = np.quantile(reps, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(value), float(min(lo, value)), float(max(hi, value))
