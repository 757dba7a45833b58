"""Per-experiment report: statistics (JSON), Markdown summary, thesis-style plots, TUM files."""
import json
import math
import pathlib

import numpy as np
from quad_common import relative_attitude as relative
from quad_common import rotations as rot

from . import metrics
from .metrics import AXES

# The thesis's own figures (hand-moved experiment, V-SLAM vs IMU, ch. 5).
THESIS = {
    'pitch': {'mean_deg': 0.80, 'std_deg': 1.53},
    'roll': {'mean_deg': 0.44, 'std_deg': 2.36},
    'latency_ms': 1000.0,
    'rate_hz': 10.0,
}


def _clean(x):
    """JSON-safe: NaN/inf → None, numpy → python."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def evaluate(log, skip_s=1.0, settle_s=2.0, control_from_s=0.0):
    """Report dict of one FlightLog (control statistics from control_from_s after the start)."""
    rep = {'experiment': log.name, 'estimators': {}}
    t0 = log.truth.t[0] if log.truth is not None and len(log.truth) else None
    if t0 is None:
        starts = [s.t[0] for s in log.estimates.values() if len(s)]
        t0 = min(starts) if starts else 0.0
    rep['t0'] = t0
    ends = [s.t[-1] for s in log.estimates.values() if len(s)]
    if log.truth is not None and len(log.truth):
        ends.append(log.truth.t[-1])
    rep['duration_s'] = (max(ends) - t0) if ends else 0.0
    rep['skip_s'] = skip_s
    names = [n for n in ('vslam', 'dcm', 'autopilot') if n in log.estimates]
    for name in names:
        est = log.estimates[name]
        e = {'samples': len(est),
             'rate_hz': (len(est) - 1) / (est.t[-1] - est.t[0]) if len(est) > 1 else 0.0}
        if log.truth is not None:
            _, err = metrics.attitude_errors(est, log.truth, t_min=t0 + skip_s)
            e['vs_truth'] = metrics.axis_stats(err)
            # The same with the constant initial-alignment rotation removed: the estimator's
            # own error (its world frame came from an IMU attitude with its own error).
            aligned, _, angle = metrics.align_world(est, log.truth, t_min=t0 + skip_s)
            _, err = metrics.attitude_errors(aligned, log.truth, t_min=t0 + skip_s)
            e['vs_truth_aligned'] = metrics.axis_stats(err)
            e['alignment_offset_deg'] = angle
        for other in names:
            if other != name:
                _, err = metrics.attitude_errors(est, log.estimates[other], t_min=t0 + skip_s)
                e[f'vs_{other}'] = metrics.axis_stats(err)
        if _scores_relative(log):
            # motion since the first scored sample against the truth's, the fixed rotation
            # between the two body frames solved from the data: the figure when the
            # estimator's world is not the truth's (real data against motion capture)
            e['relative_attitude'] = metrics.relative_block(
                metrics.relative_attitude(est, log.truth, t_min=t0 + skip_s))
        rep['estimators'][name] = e
    if log.status:
        st = log.status
        v = rep['estimators'].setdefault('vslam', {})
        v['latency_ms'] = metrics.percentiles(st['latency_ms'])
        v['processing_ms'] = metrics.percentiles(st['processing_time_ms'])
        n = len(st['state'])
        v['tracking'] = {
            'frames': n,
            'tracking_fraction': float(np.mean(st['state'] == 1)) if n else 0.0,
            'lost_frames': int(np.sum(st['state'] == 2)),
            'resets': int(st['reset_count'].max() - st['reset_count'].min()) if n else 0,
            'mean_features_in_map': float(np.mean(st['features_in_map'])) if n else 0.0,
            'mean_features_matched': float(np.mean(st['features_matched'])) if n else 0.0,
            'match_ratio': (float(np.sum(st['features_matched'])
                                  / max(1.0, np.sum(st['features_predicted'])))),
            'mean_nis': float(np.nanmean(st['mean_nis'])) if n else float('nan'),
            'frames_dropped': int(st['frames_dropped'].max()) if n else 0,
        }
    if log.controller and log.truth is not None:
        rep['control'] = control_report(log, settle_s, control_from_s)
    return _clean(rep)


def _scores_relative(log):
    """Whether the relative attitude is reported: a truth and a V-SLAM pose."""
    return log.truth is not None and len(log.truth) > 1 and 'vslam' in log.estimates


def control_report(log, settle_s, from_s=0.0):
    """Attitude tracking of the controller: truth vs the RC reference it was given, from
    from_s after the start."""
    c = log.controller
    truth_e = log.truth.euler_deg()
    t_from = log.truth.t[0] + from_s
    # Zero-order hold of the reference at the truth stamps.
    idx = np.searchsorted(c['t'], log.truth.t, side='right') - 1
    valid = (idx >= 0) & (log.truth.t >= t_from)
    t = log.truth.t[valid]
    ref = c['reference_deg'][idx[valid]]
    err = metrics.wrap_deg(truth_e[valid] - ref)
    changes = [x for x in metrics.change_times(c['t'], c['reference_deg']) if x >= t_from]
    mask = metrics.settled_mask(t, changes, settle_s, t_start=t_from)
    out = {'from_s': from_s, 'settle_s': settle_s, 'settled': metrics.axis_stats(err[mask]),
           'all': metrics.axis_stats(err), 'reference_changes': len(changes)}
    steps = []
    ref_all = c['reference_deg']
    for tc in changes:
        k = int(np.searchsorted(c['t'], tc))
        before, after = ref_all[max(k - 1, 0)], ref_all[k]
        axis = int(np.argmax(np.abs(metrics.wrap_deg(after - before))))
        nxt = [x for x in changes if x > tc]
        window = (nxt[0] - tc) if nxt else (t[-1] - tc)
        y = np.unwrap(np.radians(truth_e[valid][:, axis]))
        y0 = math.radians(before[axis])
        y1 = y0 + math.radians(metrics.wrap_deg(after[axis] - before[axis]))
        # Unwrap the truth around the step's start value.
        y = y + 2 * math.pi * np.round((y0 - y[np.searchsorted(t, tc) - 1]) / (2 * math.pi))
        r = metrics.step_response(t, np.degrees(y), tc, math.degrees(y0), math.degrees(y1),
                                  window)
        end = (t > tc + window - 1.0) & (t <= tc + window)
        r['final_error_deg'] = (float(np.mean(np.abs(err[end][:, axis]))) if end.any()
                                else float('nan'))
        r.update({'t': float(tc - log.truth.t[0]), 'axis': AXES[axis],
                  'from_deg': float(before[axis]), 'to_deg': float(after[axis])})
        steps.append(r)
    out['steps'] = steps
    after = c['t'] >= t_from
    src = c['source_active'][after]
    out['vision_source_fraction'] = float(np.mean(src == 1)) if len(src) else 0.0
    out['vision_stale_fraction'] = (float(np.mean(c['vision_stale'][after])) if len(src)
                                    else 0.0)
    return out


# -- outputs -------------------------------------------------------------------------------
def write_tum(log, out_dir):
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    if log.truth is not None:
        files.append(out_dir / f'{log.name}_truth.tum')
        files[-1].write_text('\n'.join(metrics.tum_lines(log.truth.t, log.truth.q,
                                                         log.truth_pos)) + '\n')
    for name, s in log.estimates.items():
        files.append(out_dir / f'{log.name}_{name}.tum')
        files[-1].write_text('\n'.join(metrics.tum_lines(s.t, s.q, log.positions.get(name)))
                             + '\n')
    return files


def plot(log, rep, out_dir):
    """Thesis-style figures: angles vs time, error histograms, tracking statistics."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = rep['t0']
    files = []
    style = {'dcm': ('tab:blue', 'IMU (DCM)'), 'vslam': ('tab:red', 'vision (V-SLAM)'),
             'autopilot': ('tab:purple', 'autopilot')}

    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for i, ax in enumerate(axes):
        if log.truth is not None:
            ax.plot(log.truth.t - t0, log.truth.euler_deg()[:, i], 'k-', lw=1.0,
                    label='ground truth')
        if log.controller:
            ax.step(log.controller['t'] - t0, log.controller['reference_deg'][:, i], 'g--',
                    where='post', lw=1.0, label='reference (RC)')
        for name, s in log.estimates.items():
            color, label = style.get(name, ('gray', name))
            ax.plot(s.t - t0, s.euler_deg()[:, i], '-', color=color, lw=0.8, label=label)
        ax.set_ylabel(f'{AXES[i]} [deg]')
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc='upper right', fontsize=8, ncol=4)
    axes[-1].set_xlabel('time [s]')
    fig.suptitle(f'{log.name}: attitude')
    fig.tight_layout()
    files.append(out_dir / f'{log.name}_attitude.png')
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)

    if log.truth is not None and log.estimates:
        fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
        for name, s in log.estimates.items():
            _, err = metrics.attitude_errors(s, log.truth, t_min=t0 + rep['skip_s'])
            color, label = style.get(name, ('gray', name))
            for i, ax in enumerate(axes):
                if len(err):
                    rms = float(np.sqrt(np.mean(err[:, i] ** 2)))
                    ax.hist(err[:, i], bins=60, alpha=0.5, color=color,
                            label=f'{label} rms {rms:.2f}°')
        for i, ax in enumerate(axes):
            ax.set_xlabel(f'{AXES[i]} error vs truth [deg]')
            ax.legend(fontsize=7)
            ax.grid(True, alpha=0.3)
        fig.suptitle(f'{log.name}: estimation error histograms')
        fig.tight_layout()
        files.append(out_dir / f'{log.name}_errors.png')
        fig.savefig(files[-1], dpi=110)
        plt.close(fig)

    if log.status:
        st = log.status
        fig, axes = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
        axes[0].plot(st['t'] - t0, st['features_in_map'], label='in map')
        axes[0].plot(st['t'] - t0, st['features_predicted'], label='predicted visible')
        axes[0].plot(st['t'] - t0, st['features_matched'], label='matched')
        axes[0].set_ylabel('features')
        axes[0].legend(fontsize=8)
        axes[1].plot(st['t'] - t0, st['processing_time_ms'], label='processing [ms]')
        axes[1].plot(st['t'] - t0, st['latency_ms'], label='image → pose latency [ms]')
        axes[1].set_ylabel('ms')
        axes[1].set_xlabel('time [s]')
        axes[1].legend(fontsize=8)
        for ax in axes:
            ax.grid(True, alpha=0.3)
        fig.suptitle(f'{log.name}: V-SLAM tracking')
        fig.tight_layout()
        files.append(out_dir / f'{log.name}_tracking.png')
        fig.savefig(files[-1], dpi=110)
        plt.close(fig)
    return files


def plot_relative(log, rep, out_dir):
    """Relative attitude against the truth (motion since the first scored sample, in the
    truth's body axes: each estimate mapped by its solved rotation X) and its error angle;
    the figure's path, or None when the report has no relative attitude."""
    if not _scores_relative(log):
        return None
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = rep['t0']
    style = {'dcm': ('tab:blue', 'IMU (DCM)'), 'vslam': ('tab:red', 'vision (V-SLAM)'),
             'autopilot': ('tab:purple', 'autopilot')}
    fig, axes = plt.subplots(4, 1, figsize=(10, 9.5), sharex=True)
    truth_drawn = False
    for name, s in log.estimates.items():
        res = metrics.relative_attitude(s, log.truth, t_min=t0 + rep['skip_s'])
        if res is None:
            continue
        t, r = res
        ok = np.isfinite(r.err_deg)
        _, q_ref = metrics.interpolate(log.truth, t[ok])
        G = relative.relative(q_ref)
        E = relative.relative(s.q[np.searchsorted(s.t, t[ok])])
        mapped = np.einsum('ij,njk,lk->nil', r.X, E, r.X)     # X E Xᵀ: in the truth's axes
        color, label = style.get(name, ('gray', name))
        e_truth = np.degrees(np.array([rot.rotation_to_euler(m) for m in G]))
        e_est = np.degrees(np.array([rot.rotation_to_euler(m) for m in mapped]))
        for i in range(3):
            if not truth_drawn:
                axes[i].plot(t[ok] - t0, e_truth[:, i], 'k-', lw=1.0, label='motion capture')
            axes[i].plot(t[ok] - t0, e_est[:, i], '-', color=color, lw=0.8, label=label)
        truth_drawn = True
        axes[3].plot(t[ok] - t0, r.err_deg[ok], '-', color=color, lw=0.8,
                     label=f'{label}: rms {r.rms_deg:.2f}°, max {r.max_deg:.2f}°')
    for i, a in enumerate(AXES):
        axes[i].set_ylabel(f'{a} since start [deg]')
    axes[3].set_ylabel('error [deg]')
    axes[-1].set_xlabel('time [s]')
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(loc='upper right', fontsize=8)
    fig.suptitle(f'{log.name}: relative attitude vs truth (motion since {rep["skip_s"]:g} s, '
                 'body rotation solved)')
    fig.tight_layout()
    path = out_dir / f'{log.name}_relative_attitude.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _f(x, fmt='{:.2f}'):
    return '—' if x is None else fmt.format(x)


def markdown(reports):
    lines = ['# Flight evaluation', '']
    for name, rep in reports.items():
        lines += [f'## {name}', '', f'Duration {_f(rep["duration_s"], "{:.1f}")} s '
                  f'(first {rep["skip_s"]} s skipped in the statistics).', '',
                  '| estimator | vs | roll mean / std / rms [°] | pitch mean / std / rms [°] '
                  '| yaw mean / std / rms [°] |', '|---|---|---|---|---|']
        for est, e in rep['estimators'].items():
            for key in sorted(k for k in e if k.startswith('vs_')):
                cells = [f'{_f(e[key][a]["mean_deg"])} / {_f(e[key][a]["std_deg"])} / '
                         f'{_f(e[key][a]["rms_deg"])}' for a in AXES]
                lines.append(f'| {est} | {key[3:]} | ' + ' | '.join(cells) + ' |')
        rel = {est: e['relative_attitude'] for est, e in rep['estimators'].items()
               if 'relative_attitude' in e}
        if rel:
            lines += ['', 'Relative attitude vs truth (the motion since the first scored '
                      'sample; the fixed rotation between the two body frames solved from '
                      'the data, so the two worlds may differ):', '',
                      '| estimator | rms [°] | max [°] | samples | solved rotation roll / '
                      'pitch / yaw [°] |', '|---|---|---|---|---|']
            for est, r in rel.items():
                lines.append(f'| {est} | {_f(r["rms_deg"])} | {_f(r["max_deg"])} | {r["n"]} | '
                             + ' / '.join(_f(v) for v in r['mount_rpy_deg']) + ' |')
        v = rep['estimators'].get('vslam', {})
        if 'latency_ms' in v:
            tr = v['tracking']
            lines += ['', f'V-SLAM: {_f(v.get("rate_hz"), "{:.1f}")} Hz, latency median '
                      f'{_f(v["latency_ms"]["median"])} ms / p99 {_f(v["latency_ms"]["p99"])} '
                      f'ms, processing median {_f(v["processing_ms"]["median"])} ms; '
                      f'tracking {100 * tr["tracking_fraction"]:.1f} % of '
                      f'{tr["frames"]} frames, {tr["lost_frames"]} LOST, {tr["resets"]} resets, '
                      f'{_f(tr["mean_features_matched"], "{:.1f}")} features matched of '
                      f'{_f(tr["mean_features_in_map"], "{:.1f}")} in the map '
                      f'(match ratio {_f(tr["match_ratio"])}).']
        if 'control' in rep:
            c = rep['control']['settled']
            lines += ['', f'Control (truth − RC reference, settled, {rep["control"]["settle_s"]}'
                      ' s after each change): ' + ', '.join(
                          f'{a} rms {_f(c[a]["rms_deg"])}°' for a in AXES)
                      + '; vision source active '
                      f'{100 * rep["control"]["vision_source_fraction"]:.0f} % of the time.']
            for s in rep['control']['steps']:
                lines.append(f'- step at {s["t"]:.1f} s, {s["axis"]} {s["from_deg"]:.1f}° → '
                             f'{s["to_deg"]:.1f}°: overshoot {_f(s["overshoot_pct"], "{:.1f}")} %,'
                             f' 2 % settling {_f(s["settling_s"])} s, final error '
                             f'{_f(s["final_error_deg"])}°')
        lines.append('')
    hm = reports.get('hand_moved')
    if hm and 'vslam' in hm['estimators'] and 'vs_dcm' in hm['estimators']['vslam']:
        vd = hm['estimators']['vslam']['vs_dcm']
        vt = hm['estimators']['vslam'].get('vs_truth', {})
        va = hm['estimators']['vslam'].get('vs_truth_aligned', {})
        lat = hm['estimators']['vslam'].get('latency_ms', {}).get('median')
        rate = hm['estimators']['vslam'].get('rate_hz')
        lines += ['## Against the thesis (hand-moved experiment)', '',
                  '| quantity | thesis (real rig) | this run (simulation) |', '|---|---|---|',
                  f'| pitch, V-SLAM − IMU: mean / std [°] | 0.80 / 1.53 | '
                  f'{_f(vd["pitch"]["mean_deg"])} / {_f(vd["pitch"]["std_deg"])} |',
                  f'| roll, V-SLAM − IMU: mean / std [°] | 0.44 / 2.36 | '
                  f'{_f(vd["roll"]["mean_deg"])} / {_f(vd["roll"]["std_deg"])} |',
                  '| V-SLAM vs ground truth rms roll / pitch / yaw [°] | not measurable | '
                  + ' / '.join(_f(vt.get(a, {}).get('rms_deg')) for a in AXES) + ' |',
                  '| the same, initial alignment removed [°] | not measurable | '
                  + ' / '.join(_f(va.get(a, {}).get('rms_deg')) for a in AXES) + ' |',
                  f'| latency | ≈ 1000 ms | {_f(lat)} ms (median) |',
                  f'| estimate rate | 10 Hz onboard | {_f(rate, "{:.1f}")} Hz |', '']
    return '\n'.join(lines)


def write_report(reports, out_dir):
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / 'report.json').write_text(json.dumps({'experiments': reports}, indent=2))
    (out_dir / 'summary.md').write_text(markdown(reports))
    return out_dir / 'report.json', out_dir / 'summary.md'
