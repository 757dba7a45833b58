"""1-point RANSAC for EKF matches (Civera, Grasa, Davison & Montiel 2010).

The EKF prior already constrains the camera motion tightly, so a single match is enough to
form a hypothesis: the state is updated with that match alone (partial EKF update
Δx_i = K_i ν_i, K_i = P H_iᵀ S_i⁻¹), the other matches' innovations are predicted after that
update (to first order, ν_j − H_j Δx_i) and matches closer than `threshold_px` count as
low-innovation inliers. The hypothesis with most inliers wins; the filter is then updated
with its inliers, and the remaining matches are re-tested against the updated state with
the usual χ² gate (rescue of high-innovation inliers). With the few matches of an EKF
frame every match is tried as a hypothesis; a consensus smaller than `min_consensus` of
the matches is not trusted (the caller then keeps the gated matches as they are).
(The outlier injector of the tests and benchmarks: test/outliers.py.)
"""
from dataclasses import dataclass

import numpy as np


@dataclass
class RansacResult:
    inliers: np.ndarray      # low-innovation inliers of the best hypothesis (m,) [bool]
    hypotheses: int          # hypotheses tried [count]
    best: int                # index of the winning match, -1 if none


def select(nu, H, PHt, S, threshold_px, max_hyp, rng):
    """Best 1-point hypothesis over m matches (every match is tried, up to max_hyp at random).

    nu (2m) innovations, H (2m×n), PHt = P Hᵀ (n×2m), S = H P Hᵀ + R (2m×2m). Hypotheses are
    ranked by the MSAC cost Σ min(|ν_j − H_j Δx_i|², threshold²), which breaks ties between
    equally large consensus sets by how well they fit.
    """
    m = nu.size // 2
    order = rng.permutation(m)[:max(1, min(max_hyp, m))]
    best_in = np.zeros(m, dtype=bool)
    best_cost, best_i = np.inf, -1
    thr2 = threshold_px * threshold_px
    for i in order:
        sl = slice(2 * i, 2 * i + 2)
        try:
            Ki = np.linalg.solve(S[sl, sl], PHt[:, sl].T).T        # n × 2
        except np.linalg.LinAlgError:
            continue
        dx = Ki @ nu[sl]
        res = (nu - H @ dx).reshape(m, 2)
        r2 = np.einsum('ij,ij->i', res, res)
        cost = float(np.minimum(r2, thr2).sum())
        if cost < best_cost:
            best_cost, best_i, best_in = cost, int(i), r2 <= thr2
    return RansacResult(best_in, len(order), best_i)
