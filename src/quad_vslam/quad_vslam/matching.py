"""Active search (thesis ch. 4): NCC template matching inside the innovation ellipse."""
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass
class Match:
    uv: np.ndarray     # sub-pixel position of the template centre [px]
    score: float       # TM_CCOEFF_NORMED peak [-]


def search_box(uv, S, chi2, max_half):
    """Half-sizes [px] of the box bounding the χ² ellipse νᵀS⁻¹ν ≤ chi2, clamped."""
    hx = min(max_half, max(1.0, np.sqrt(chi2 * max(S[0, 0], 0.0))))
    hy = min(max_half, max(1.0, np.sqrt(chi2 * max(S[1, 1], 0.0))))
    return hx, hy


def _parabola(lo, mid, hi):
    """Offset of the vertex of the parabola through (−1, lo), (0, mid), (1, hi), in [−½, ½]."""
    den = lo - 2.0 * mid + hi
    if not den < 0.0:
        return 0.0
    off = 0.5 * (lo - hi) / den
    return min(0.5, max(-0.5, off))


def search(image, template, uv, S, chi2=5.991, min_score=0.80, max_half=60.0,
           unique_margin=0.0):
    """Search `template` (odd square) around predicted pixel `uv` inside the χ² ellipse of S.

    Returns a Match or None. The correlation peak is refined to sub-pixel precision with a
    parabola through the peak and its neighbours along x and y. With `unique_margin` > 0 a
    match is ambiguous, and None is returned, when another local maximum of the correlation
    inside the ellipse scores at least `min_score` and within `unique_margin` of the best:
    repeated texture (a checkerboard, a row of dots) would otherwise give a peak one period
    off, and every feature on that texture the same wrong shift, which no gate or RANSAC
    consensus can tell from a true motion.
    """
    th = template.shape[0] // 2
    hx, hy = search_box(uv, S, chi2, max_half)
    h, w = image.shape[:2]
    x0 = int(np.floor(uv[0] - hx)) - th
    x1 = int(np.ceil(uv[0] + hx)) + th + 1
    y0 = int(np.floor(uv[1] - hy)) - th
    y1 = int(np.ceil(uv[1] + hy)) + th + 1
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, w), min(y1, h)
    if x1 - x0 < template.shape[1] or y1 - y0 < template.shape[0]:
        return None
    res = cv2.matchTemplate(image[y0:y1, x0:x1], template, cv2.TM_CCOEFF_NORMED)
    # Mahalanobis mask: only positions inside the ellipse count
    det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
    if not det > 0.0:
        return None
    a, b, c = S[1, 1] / det, -S[0, 1] / det, S[0, 0] / det      # S⁻¹ = [[a, b], [b, c]]
    xs = np.arange(res.shape[1], dtype=float) + (x0 + th - uv[0])
    ys = np.arange(res.shape[0], dtype=float) + (y0 + th - uv[1])
    d2 = (a * xs * xs)[None, :] + (2.0 * b * ys)[:, None] * xs[None, :] + (c * ys * ys)[:, None]
    masked = np.where(d2 <= chi2, res, -1.0)
    k = int(np.argmax(masked))
    j, i = divmod(k, masked.shape[1])
    score = float(masked[j, i])
    if not score >= min_score:       # also rejects NaN from flat image regions
        return None
    if unique_margin > 0.0 and \
            second_peak(masked, j, i) >= max(min_score, score - unique_margin):
        return None
    dx = _parabola(float(res[j, i - 1]), score, float(res[j, i + 1])) \
        if 0 < i < res.shape[1] - 1 else 0.0
    dy = _parabola(float(res[j - 1, i]), score, float(res[j + 1, i])) \
        if 0 < j < res.shape[0] - 1 else 0.0
    return Match(np.array([x0 + th + i + dx, y0 + th + j + dy]), score)


def second_peak(res, j, i):
    """Highest local maximum (3×3) of the correlation surface `res` other than the one at
    (j, i) and its 8 neighbours; -1 when there is none."""
    peaks = (res >= cv2.dilate(res, np.ones((3, 3), np.uint8))) & (res > -1.0)
    peaks[max(j - 1, 0):j + 2, max(i - 1, 0):i + 2] = False
    return float(res[peaks].max()) if peaks.any() else -1.0


def distinctive(image, uv, template, radius, min_score):
    """Whether `template`, cut at `uv` from `image`, has no repeat within `radius` px: no
    other local correlation maximum there scores `min_score` or more. A feature that fails
    would be ambiguous to search (repeated texture)."""
    th = template.shape[0] // 2
    u, v = int(round(uv[0])), int(round(uv[1]))
    r = int(np.ceil(radius))
    h, w = image.shape[:2]
    x0, y0 = max(u - r - th, 0), max(v - r - th, 0)
    x1, y1 = min(u + r + th + 1, w), min(v + r + th + 1, h)
    res = cv2.matchTemplate(image[y0:y1, x0:x1], template, cv2.TM_CCOEFF_NORMED)
    res = np.nan_to_num(res, nan=-1.0)
    j, i = v - th - y0, u - th - x0
    return second_peak(res, j, i) < min_score


def extract_patch(image, uv, half):
    """Square patch of side 2·half+1 centred on the rounded pixel, or None at the border."""
    u, v = int(round(uv[0])), int(round(uv[1]))
    h, w = image.shape[:2]
    if u - half < 0 or v - half < 0 or u + half >= w or v + half >= h:
        return None
    return image[v - half:v + half + 1, u - half:u + half + 1].copy()


def warp_patch(big_patch, A, half):
    """Template of side 2·half+1 seen through the local affine map A (2×2) of the big patch.

    big_patch is centred on the feature; A maps offsets in the first image to offsets in
    the current one (the infinite homography's local linearisation).
    """
    c = big_patch.shape[0] // 2
    try:
        Ai = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return None
    # destination (i, j) ← source c + Ai·((i, j) − half)
    M = np.empty((2, 3))
    M[:, :2] = Ai
    M[:, 2] = c - Ai @ np.array([half, half], dtype=float)
    size = 2 * half + 1
    return cv2.warpAffine(big_patch, M, (size, size),
                          flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)
