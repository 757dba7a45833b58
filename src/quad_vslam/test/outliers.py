"""Outlier injector for the tests and benchmarks (not part of the installed package).

Replaces a fraction of the filter's gated matches (slam.Vslam._search, a SearchResult) by
wrong peaks as far from the prediction as the innovation gate lets through, all shifted the
same way within a frame (as repeated texture or a moving object would), so that the gate alone
cannot reject them: what 1-point RANSAC (quad_vslam.ransac) is for.
"""
import math

import numpy as np


class OutlierInjector:
    """Wraps a filter's `_search` so that a fraction of the matches become gate-passing outliers.

    Per frame one direction is drawn; each corrupted match is moved from the prediction along
    it to a Mahalanobis distance drawn in [0.6, 0.95]·√χ²_gate (inside the gate), at least
    `min_px` from the true match.
    """

    def __init__(self, vslam, fraction=0.2, seed=0, min_px=3.0):
        self.v = vslam
        self.fraction = fraction
        self.rng = np.random.default_rng(seed)
        self.min_px = min_px
        self.injected = 0
        self.passed = 0             # injected outliers inside the innovation gate
        self.total = 0
        self._inner = vslam._search
        vslam._search = self._search
        vslam.injected_fids = set()

    def _search(self, image):
        sr = self._inner(image)
        vis, uvp, S, ok, uvm, nis = sr.feats, sr.uv_pred, sr.S, sr.matched, sr.uv_meas, sr.nis
        self.v.injected_fids = set()
        idx = np.flatnonzero(ok)
        self.total += len(idx)
        if not len(idx):
            return sr
        a = self.rng.uniform(0.0, 2.0 * np.pi)
        d = np.array([np.cos(a), np.sin(a)])
        gate = self.v.cfg.chi2_gate
        for j in idx:
            if self.rng.random() >= self.fraction:
                continue
            Sinv = np.linalg.inv(S[j])
            md = self.rng.uniform(0.6, 0.95) * math.sqrt(gate)
            s = md / math.sqrt(float(d @ Sinv @ d))      # px along d at that distance
            s = max(s, self.min_px + float(np.linalg.norm(uvm[j] - uvp[j])))
            uvm[j] = uvp[j] + s * d
            nu = uvm[j] - uvp[j]
            d2 = float(nu @ Sinv @ nu)
            if d2 > gate:                                 # the gate would catch it
                ok[j] = False
                uvm[j] = np.nan
                nis[j] = 0.0
            else:
                nis[j] = d2
                self.passed += 1
            self.injected += 1
            self.v.injected_fids.add(vis[j].fid)
        return sr
