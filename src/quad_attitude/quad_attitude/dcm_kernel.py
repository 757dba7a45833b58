"""The robust DCM step (``dcm.update``'s default mode) compiled: one call per sample.

``step(s, k, gx, gy, gz, ax, ay, az, mx, my, mz, has_mag, dt)`` advances the flat state
array ``s`` in place (layout below; ``dcm.DcmFilter`` packs and unpacks it) with the
constants ``k`` (``dcm._fast_constants`` followed by kp_startup and still_rate). It is
``dcm.update``'s fast robust path (the reference's kinematics, ``dcm._propagate``) written
over arrays so that numba compiles it (``step`` is None without numba: ``DcmFilter`` then
runs ``dcm.update``). Why compiled: in CPython the per-sample cost of the ~250 float operations
and of building the immutable state is the floor of the pure path (~3 us); a compiled call
costs its dispatch (~0.5 us). test_dcm_fast.py checks it against ``dcm._update_robust``.

Layout of ``s`` (float64, SIZE): R row-major [0:9], omega_I [9:12], last accel [12:15],
omega [15:18], w [18], t [19], vib [20], err [21], gyro_lp [22:25], gyro_lp set (0/1) [25],
still_sum [26:39], still_n [39], align [40:43], err_mean [43:46], align_j [46],
align_var [47:50], mag_ref [50:53], mag_dev [53:55], mag_t [55], mag_low [56].
"""
import math

import numpy as np

try:
    import numba
except ImportError:          # the pure path runs (dcm.DcmFilter)
    numba = None

(R, OI, ACC, OMEGA, W, T, VIB, ERR, GLP, GLP_SET, STILL, STILL_N, ALIGN, EMEAN, AJ, AVAR, MREF,
 MDEV, MT, MLOW) = (0, 9, 12, 15, 18, 19, 20, 21, 22, 25, 26, 39, 40, 43, 46, 47, 50, 53, 55, 56)
SIZE = 57
STILL_TAU = 0.1         # = dcm.STILL_TAU [s]
STILL_MIN = 40          # = dcm.STILL_MIN [-]
STILL_BLOCK = 0.25      # = dcm.STILL_BLOCK [s]
MAG_REF_MIN = 40        # = dcm.MAG_REF_MIN [-]
INV_MAG_TAU = 10.0      # = 1 / dcm.MAG_TAU [1/s]
MAG_RECOVER_S = 30.0    # = dcm.MAG_RECOVER_S [s]


def pack(state) -> np.ndarray:
    """The flat array of a dcm.DcmState (fields unpacks it)."""
    s = np.zeros(SIZE)
    s[R:W + 1] = state.r + state.omega_i + state.accel_f + state.omega + (state.accel_weight,)
    s[T:ERR + 1] = state.t, state.vib, state.err
    if state.gyro_lp is not None:
        s[GLP:GLP_SET + 1] = state.gyro_lp + (1.0,)
    s[STILL:STILL_N] = state.still_sum
    s[STILL_N] = state.still_n
    s[ALIGN:AJ] = state.align + state.err_mean
    s[AJ] = state.align_j
    s[AVAR:MREF] = state.align_var
    s[MREF:MDEV] = state.mag_ref
    s[MDEV:MT] = state.mag_dev
    s[MT], s[MLOW] = state.mag_t, state.mag_low
    return s


def fields(s):
    """The dcm.DcmState fields of a flat array, in DcmState's order (pack's inverse)."""
    v = s.tolist()
    return (tuple(v[R:OI]), tuple(v[OI:ACC]), tuple(v[ACC:OMEGA]), tuple(v[OMEGA:W]), v[W],
            v[T], v[VIB], v[ERR], tuple(v[GLP:GLP_SET]) if v[GLP_SET] else None,
            tuple(v[STILL:STILL_N]), int(v[STILL_N]), tuple(v[ALIGN:EMEAN]),
            tuple(v[EMEAN:AJ]), v[AJ], tuple(v[AVAR:MREF]), tuple(v[MREF:MDEV]),
            tuple(v[MDEV:MT]), v[MT], v[MLOW])


def _clamp(v, lo, hi):
    if v > hi:
        return hi
    if v < lo:
        return lo
    return v


def _startup_bias(s, lim):
    """omega_I from the closed start-up average (dcm._startup_bias)."""
    n = s[STILL + 3]
    if n >= STILL_MIN:
        s[OI] = min(max(-s[STILL] / n, -lim), lim)
        s[OI + 1] = min(max(-s[STILL + 1] / n, -lim), lim)
        s[OI + 2] = min(max(-s[STILL + 2] / n, -lim), lim)


def _startup_average(s, gx, gy, gz, dev, dt, t, still_rate):
    """One sample of the start-up gyro average (dcm._startup_average); True: closed."""
    if s[GLP_SET] == 0.0:
        s[GLP], s[GLP + 1], s[GLP + 2], s[GLP_SET] = gx, gy, gz, 1.0
    else:
        ag = dt / STILL_TAU if dt < STILL_TAU else 1.0
        s[GLP] += ag * (gx - s[GLP])
        s[GLP + 1] += ag * (gy - s[GLP + 1])
        s[GLP + 2] += ag * (gz - s[GLP + 2])
    if abs(dev) >= 0.1:
        return False
    c, q, b = STILL, STILL + 4, STILL + 8        # committed, previous and current block
    n = s[c + 3] + s[q + 3] + s[b + 3]
    if n >= 10:
        ex = s[GLP] - (s[c] + s[q] + s[b]) / n
        ey = s[GLP + 1] - (s[c + 1] + s[q + 1] + s[b + 1]) / n
        ez = s[GLP + 2] - (s[c + 2] + s[q + 2] + s[b + 2]) / n
        if math.sqrt(ex * ex + ey * ey + ez * ez) > still_rate:
            return True
    s[b] += gx
    s[b + 1] += gy
    s[b + 2] += gz
    s[b + 3] += 1.0
    if t - s[STILL + 12] >= STILL_BLOCK:
        for i in range(4):
            s[c + i] += s[q + i]
            s[q + i] = s[b + i]
            s[b + i] = 0.0
        s[STILL + 12] = t
    return False


def _significant(d, v, sig):
    """d * d^2 / (d^2 + sig v), 0 if both are 0 (dcm._significant)."""
    d2 = d * d
    den = d2 + sig * v
    return d * d2 / den if den > 0.0 else 0.0


def _step(s, k, gx, gy, gz, ax, ay, az, mx, my, mz, has_mag, dt):
    inv_g, inv_band, tau, inv_tau, t_start, c_vib, c_err = k[0], k[1], k[2], k[3], k[4], k[5], \
        k[6]
    kp_min, dkp, ki_rp, ki_yaw, inv_rate, nk_align, la = k[7], k[8], k[9], k[10], k[11], \
        k[12], k[13]
    lim, sig = k[19], k[23]
    oix, oiy, oiz = s[OI], s[OI + 1], s[OI + 2]
    # r_z at the sample's time: the row of R (I + S(q)), q = (gyro - bias) dt: r + r x q
    qx, qy, qz = (gx + oix) * dt, (gy + oiy) * dt, (gz + oiz) * dt
    r20 = s[6] + s[7] * qz - s[8] * qy
    r21 = s[7] + s[8] * qx - s[6] * qz
    r22 = s[8] + s[6] * qy - s[7] * qx
    dlx, dly, dlz = s[ALIGN], s[ALIGN + 1], s[ALIGN + 2]
    t = s[T] + dt
    an = math.sqrt(ax * ax + ay * ay + az * az)
    dev = an * inv_g - 1.0
    wm = 1.0 + dev * inv_band if dev < 0.0 else 1.0 - dev * inv_band
    if wm < 0.0:
        wm = 0.0
    if an > 1e-6:       # e_rp = (u + d x u) x r_z, u = a / |a|, d: delta's significant part
        ia = 1.0 / an
        if sig != 0.0:
            bx = _significant(dlx, s[AVAR], sig)
            by = _significant(dly, s[AVAR + 1], sig)
            bz = _significant(dlz, s[AVAR + 2], sig)
        else:
            bx, by, bz = dlx, dly, dlz
        vx = (ax + by * az - bz * ay) * ia
        vy = (ay + bz * ax - bx * az) * ia
        vz = (az + bx * ay - by * ax) * ia
        ex = vy * r22 - vz * r21
        ey = vz * r20 - vx * r22
        ez = vx * r21 - vy * r20
    else:
        ex = ey = ez = 0.0
    al = dt * inv_tau if dt < tau else 1.0        # trust statistics
    vib = s[VIB] + al * (dev * dev - s[VIB])
    s[EMEAN] += al * (ex - s[EMEAN])
    s[EMEAN + 1] += al * (ey - s[EMEAN + 1])
    s[EMEAN + 2] += al * (ez - s[EMEAN + 2])
    ux, uy, uz = ex - s[EMEAN], ey - s[EMEAN + 1], ez - s[EMEAN + 2]
    err = s[ERR] + al * (ux * ux + uy * uy + uz * uz - s[ERR])
    if t > t_start:
        w = wm / (1.0 + vib * c_vib + err * c_err)
        kp_e = kp_min * wm + dkp * w
        wx, wy, wz = gx + oix, gy + oiy, gz + oiz
        wr = 1.0 - math.sqrt(wx * wx + wy * wy + wz * wz) * inv_rate
        if wr < 0.0:
            wr = 0.0
        wr = w + (1.0 - w) * wr
        kiy = ki_yaw * wr
        if nk_align != 0.0:
            s[AJ] += w * (wx * wx + wy * wy + wz * wz) * dt
            ka = nk_align * w * dt / (1.0 + s[AJ] * k[22])
            cx, cy = ka * (wy * ez - wz * ey), ka * (wz * ex - wx * ez)
            cz = ka * (wx * ey - wy * ex)
            dlx = _clamp(dlx + cx, -la, la)
            dly = _clamp(dly + cy, -la, la)
            dlz = _clamp(dlz + cz, -la, la)
            s[AVAR] += cx * cx
            s[AVAR + 1] += cy * cy
            s[AVAR + 2] += cz * cz
        if s[STILL_N] == 0.0:    # start-up over with the average still open: it is the bias
            _startup_bias(s, lim)
            oix, oiy, oiz = s[OI], s[OI + 1], s[OI + 2]
            s[STILL_N] = -1.0
        ki_e = ki_rp * w * wr * dt
        oix += ki_e * ex
        oiy += ki_e * ey
        oiz += ki_e * ez
    else:               # start-up: fast P gain, no integral, the still gyro averaged
        kp_e, w, kiy = k[25] * wm, wm, 0.0
        if s[STILL_N] == 0.0:
            if _startup_average(s, gx, gy, gz, dev, dt, t, k[26]):
                _startup_bias(s, lim)     # motion: the average is closed, it is the bias
                oix, oiy, oiz = s[OI], s[OI + 1], s[OI + 2]
                s[STILL_N] = -1.0
    px, py, pz = kp_e * ex, kp_e * ey, kp_e * ez
    if k[15] != 0.0 and has_mag:
        # the field in world x, y by the rows of R (I + S(q)), as r_z above
        hx = (s[0] + s[1] * qz - s[2] * qy) * mx + (s[1] + s[2] * qx - s[0] * qz) * my + \
            (s[2] + s[0] * qy - s[1] * qx) * mz
        hy = (s[3] + s[4] * qz - s[5] * qy) * mx + (s[4] + s[5] * qx - s[3] * qz) * my + \
            (s[5] + s[3] * qy - s[4] * qx) * mz
        hn = math.sqrt(hx * hx + hy * hy)
        if hn > 0.0:
            e_w = (hx * k[17] - hy * k[18]) / hn
            # the field's agreement with the start-up reference (dcm._update_robust)
            mn = math.sqrt(mx * mx + my * my + mz * mz)
            up = (r20 * mx + r21 * my + r22 * mz) / mn
            n_ref = s[MREF]
            if n_ref >= MAG_REF_MIN and t > t_start:
                am = (t - s[MT]) * INV_MAG_TAU
                if am > 1.0:
                    am = 1.0
                s[MDEV] += am * (mn * n_ref / s[MREF + 1] - 1.0 - s[MDEV])
                s[MDEV + 1] += am * (up - s[MREF + 2] / n_ref - s[MDEV + 1])
                wd = 1.0 + (s[MDEV] * s[MDEV] + s[MDEV + 1] * s[MDEV + 1]) * k[24]
                e_w /= wd
                s[MLOW] = s[MLOW] + (t - s[MT]) if wd > 2.0 else 0.0
                if s[MLOW] > MAG_RECOVER_S:     # it stayed: the field, learned again
                    s[MREF] = s[MREF + 1] = s[MREF + 2] = 0.0
                    s[MDEV] = s[MDEV + 1] = s[MLOW] = 0.0
            else:
                s[MREF] += 1.0
                s[MREF + 1] += mn
                s[MREF + 2] += up
            s[MT] = t
            kpy, kiy = k[16] * e_w, kiy * e_w * dt
            px += kpy * r20
            py += kpy * r21
            pz += kpy * r22
            oix += kiy * r20
            oiy += kiy * r21
            oiz += kiy * r22
    oix, oiy, oiz = _clamp(oix, -lim, lim), _clamp(oiy, -lim, lim), _clamp(oiz, -lim, lim)
    wx, wy, wz = gx + oix, gy + oiy, gz + oiz
    _propagate(s, (wx + px) * dt, (wy + py) * dt, (wz + pz) * dt, k[21] != 0.0)
    s[OI], s[OI + 1], s[OI + 2] = oix, oiy, oiz
    s[ACC], s[ACC + 1], s[ACC + 2] = ax, ay, az
    s[OMEGA], s[OMEGA + 1], s[OMEGA + 2] = wx, wy, wz
    s[W], s[T], s[VIB], s[ERR] = w, t, vib, err
    s[ALIGN], s[ALIGN + 1], s[ALIGN + 2] = dlx, dly, dlz


def _propagate(s, dx, dy, dz, second):
    """R <- R (I + S(d) [+ S(d)^2 / 2]), orthogonalised and renormalised (dcm._propagate)."""
    r00, r01, r02, r10, r11, r12 = s[0], s[1], s[2], s[3], s[4], s[5]
    a00 = r00 + r01 * dz - r02 * dy
    a01 = r01 - r00 * dz + r02 * dx
    a02 = r02 + r00 * dy - r01 * dx
    a10 = r10 + r11 * dz - r12 * dy
    a11 = r11 - r10 * dz + r12 * dx
    a12 = r12 + r10 * dy - r11 * dx
    if second:
        h = 0.5 * (dx * dx + dy * dy + dz * dz)
        u0 = 0.5 * (r00 * dx + r01 * dy + r02 * dz)
        u1 = 0.5 * (r10 * dx + r11 * dy + r12 * dz)
        a00 += u0 * dx - h * r00
        a01 += u0 * dy - h * r01
        a02 += u0 * dz - h * r02
        a10 += u1 * dx - h * r10
        a11 += u1 * dy - h * r11
        a12 += u1 * dz - h * r12
    e = 0.5 * (a00 * a10 + a01 * a11 + a02 * a12)
    x0, x1, x2 = a00 - e * a10, a01 - e * a11, a02 - e * a12
    y0, y1, y2 = a10 - e * a00, a11 - e * a01, a12 - e * a02
    z0, z1, z2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
    e = 0.5 * (3.0 - (x0 * x0 + x1 * x1 + x2 * x2))
    s[0], s[1], s[2] = e * x0, e * x1, e * x2
    e = 0.5 * (3.0 - (y0 * y0 + y1 * y1 + y2 * y2))
    s[3], s[4], s[5] = e * y0, e * y1, e * y2
    e = 0.5 * (3.0 - (z0 * z0 + z1 * z1 + z2 * z2))
    s[6], s[7], s[8] = e * z0, e * z1, e * z2


if numba is None:
    step = None
else:
    # compiled once for float64 arguments (cached beside this file); other argument types
    # are converted, never compiled again
    _jit = numba.njit(cache=True, nogil=True)
    _clamp, _significant, _startup_bias, _startup_average, _propagate = (
        _jit(f) for f in (_clamp, _significant, _startup_bias, _startup_average, _propagate))
    step = numba.njit('void(float64[::1], float64[::1], float64, float64, float64, float64, '
                      'float64, float64, float64, float64, float64, boolean, float64)',
                      cache=True, nogil=True)(_step)
