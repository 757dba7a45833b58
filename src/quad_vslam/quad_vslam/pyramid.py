"""Coarse-to-fine active search for large innovation ellipses (fast motion).

When the χ² search box is larger than `min_half` pixels, the template is first searched at
half resolution (image and template through cv2.pyrDown, ellipse S/4, box limit halved), and
the peak is then refined at full resolution in a small window around it with the usual
NCC ≥ `ncc_min` acceptance and sub-pixel peak of `matching.search`. Small ellipses go
straight to `matching.search`. The coarse level costs about a quarter of the full search
and allows twice the search radius for the same work.
"""
import cv2
import numpy as np

from . import matching


class PyramidSearch:
    """Per-frame searcher: `search(template, uv, S)` → matching.Match or None."""

    def __init__(self, image, chi2=5.991, ncc_min=0.80, max_half=50.0, min_half=16.0,
                 coarse_ncc=0.6, refine_var=2.0, unique_margin=0.0):
        self.image = image
        self.chi2 = chi2
        self.ncc_min = ncc_min
        self.max_half = max_half            # full-resolution box limit [px]
        self.min_half = min_half            # boxes larger than this go coarse-to-fine [px]
        self.coarse_ncc = coarse_ncc        # coarse-level acceptance [-]
        self.refine_var = refine_var        # refinement window variance [px²]
        self.unique_margin = unique_margin  # ambiguity rejection at both levels [-]
        self._small = None
        self.coarse_searches = 0

    def search(self, template, uv, S):
        hx, hy = matching.search_box(uv, S, self.chi2, 4.0 * self.max_half)
        if max(hx, hy) <= self.min_half:
            return matching.search(self.image, template, uv, S, self.chi2, self.ncc_min,
                                   self.max_half, self.unique_margin)
        if self._small is None:
            self._small = cv2.pyrDown(self.image)
        self.coarse_searches += 1
        t_small = cv2.pyrDown(template)
        if t_small.shape[0] % 2 == 0:
            t_small = t_small[:-1, :-1]
        # pixel centres: full-res u ↔ half-res (u − 0.5) / 2
        uv_s = (np.asarray(uv, float) - 0.5) / 2.0
        m = matching.search(self._small, t_small, uv_s, S / 4.0, self.chi2, self.coarse_ncc,
                            self.max_half, self.unique_margin)
        if m is None:
            return None
        uv_c = 2.0 * m.uv + 0.5
        # the refined peak must stay inside the original ellipse (checked by the caller's gate)
        return matching.search(self.image, template, uv_c, np.eye(2) * self.refine_var,
                               self.chi2, self.ncc_min, self.max_half, self.unique_margin)
