"""Pole-placement design of the two-loop attitude PID (thesis §3.4) and its honest evaluation.

Closed loop of one axis (controller in ``controller.py``, plant ``angle'' = A u``):

    G(s) = (Kp Kd A s + Ki Kd A) / (s^3 + Kd A s^2 + Kp Kd A s + Ki Kd A),   A = l / I

Matching the denominator to ``(s - p1)(s - p2)(s - p3) = s^3 + a2 s^2 + a1 s + a0`` gives

    Kd = a2 / A,   Kp = a1 / a2,   Ki = a0 / a2.

Specification -> poles (the thesis's recipe):
  * sigma = 4 / Ts (2 % settling of the second-order prototype);
  * overshoot > 0: zeta = -ln(OS) / sqrt(pi^2 + ln^2 OS), poles -sigma +- j sigma/zeta
    sqrt(1 - zeta^2) (design 1: 10 %, 0.75 s -> -5.33 +- 7.28j);
  * overshoot = 0 ("no overshoot, damping > 1"): real poles -sigma +- (sigma/zeta)
    sqrt(zeta^2 - 1) with the given damping ratio; ``zeta = 3`` reproduces design 2
    (Table 3.4: 1.5 s -> poles -0.153, -5.18, third -25.9);
  * third pole = ratio x the largest |real part| of the two (5 in both thesis designs).

The prototype ignores the closed-loop zero at ``-Ki/Kp``; the evaluation below does not:
overshoot and 2 % settling come from the step response of the full G(s) (scipy.signal).
Table 3.3's gains give about 34 % overshoot, not 10 %; Table 3.4's about 2.8 % with a slow
creep from the nearly cancelled pole/zero pair near -0.15.

The thesis tables imply A = 1.05 l / I on every axis (as if l were 0.221 m): use
``--a-scale 1.05`` or ``--arm 0.221`` to reproduce them.
"""
import argparse
from dataclasses import dataclass
import json
import math
import sys
from typing import Dict, Optional, Sequence

import numpy as np
from scipy import signal

AXES = ('roll', 'pitch', 'yaw')
INERTIA = {'roll': 10.35e-3, 'pitch': 11.41e-3, 'yaw': 17.66e-3}   # Table 3.2 [kg m^2]
ARM = 0.211                                                         # Table 3.2 [m]
TABLES = {
    '3.3': {'roll': (9.8, 58.0, 1.75), 'pitch': (9.8, 58.0, 1.92), 'yaw': (9.8, 58.0, 2.98)},
    '3.4': {'roll': (4.45, 0.65, 1.46), 'pitch': (4.45, 0.65, 1.61), 'yaw': (4.45, 0.65, 2.50)},
}


@dataclass(frozen=True)
class Spec:
    overshoot_pct: float = 10.0    # prototype overshoot [%]; 0 = overdamped (use damping)
    settling_s: float = 0.75       # prototype 2 % settling time [s]
    third_pole_ratio: float = 5.0  # third pole / largest |Re| of the dominant pair [-]
    damping: float = 3.0           # damping ratio when overshoot_pct == 0 [-] (> 1)


def plant_gain(axis: str, arm: float = ARM, a_scale: float = 1.0,
               inertia: Optional[Dict[str, float]] = None) -> float:
    """A = a_scale * l / I_axis [1/(kg m)]."""
    inertia = inertia or INERTIA
    return a_scale * arm / inertia[axis]


def spec_poles(spec: Spec) -> np.ndarray:
    """Three closed-loop poles for a specification."""
    if spec.settling_s <= 0 or spec.third_pole_ratio <= 0:
        raise ValueError('settling time and third-pole ratio must be positive')
    sigma = 4.0 / spec.settling_s
    if spec.overshoot_pct > 0.0:
        if spec.overshoot_pct >= 100.0:
            raise ValueError('overshoot must be below 100 %')
        ln = math.log(spec.overshoot_pct / 100.0)
        zeta = -ln / math.sqrt(math.pi ** 2 + ln ** 2)
        wd = sigma / zeta * math.sqrt(1.0 - zeta ** 2)
        pair = [complex(-sigma, wd), complex(-sigma, -wd)]
    else:
        if spec.damping < 1.0:
            raise ValueError('overshoot 0 needs damping >= 1')
        r = sigma / spec.damping * math.sqrt(spec.damping ** 2 - 1.0)
        pair = [complex(-sigma + r, 0.0), complex(-sigma - r, 0.0)]
    third = -spec.third_pole_ratio * max(abs(p.real) for p in pair)
    return np.array(pair + [complex(third, 0.0)])


def gains_from_poles(poles: Sequence[complex], a: float):
    """(Kp, Ki, Kd) that place the closed-loop poles of G(s) for plant gain A."""
    c = np.real(np.poly(poles))          # [1, a2, a1, a0]
    a2, a1, a0 = c[1], c[2], c[3]
    if a2 <= 0 or a1 <= 0 or a0 <= 0:
        raise ValueError('poles must be in the left half plane')
    return a1 / a2, a0 / a2, a2 / a


def closed_loop(kp: float, ki: float, kd: float, a: float) -> signal.TransferFunction:
    """G(s) of one axis."""
    return signal.TransferFunction([kp * kd * a, ki * kd * a],
                                   [1.0, kd * a, kp * kd * a, ki * kd * a])


def step_metrics(kp: float, ki: float, kd: float, a: float, band: float = 0.02):
    """Real overshoot [%], settling time [s] (within +-band of 1, for good) and the response.

    Returns (overshoot_pct, settling_s, t, y, poles, zero).
    """
    g = closed_loop(kp, ki, kd, a)
    poles = np.roots(g.den)
    if np.any(poles.real >= 0):
        return math.inf, math.inf, None, None, poles, -ki / kp
    slowest = min(abs(p.real) for p in poles)
    # long enough for the slowest pole, capped (a pole nearly cancelled by the zero has a
    # negligible residue)
    t_end = min(max(10.0, 12.0 / slowest), 300.0)
    t = np.linspace(0.0, t_end, 30001)
    t, y = signal.step(g, T=t)
    overshoot = max(0.0, (y.max() - 1.0) * 100.0)
    outside = np.nonzero(np.abs(y - 1.0) > band)[0]
    settling = 0.0 if len(outside) == 0 else float(t[min(outside[-1] + 1, len(t) - 1)])
    return overshoot, settling, t, y, poles, -ki / kp


def design(spec: Spec, arm: float = ARM, a_scale: float = 1.0, inertia=None) -> dict:
    """Gains and real step metrics per axis."""
    poles = spec_poles(spec)
    out = {}
    for axis in AXES:
        a = plant_gain(axis, arm, a_scale, inertia)
        kp, ki, kd = gains_from_poles(poles, a)
        out[axis] = evaluate(kp, ki, kd, a)
        out[axis]['design_poles'] = [[p.real, p.imag] for p in poles]
    return out


def evaluate(kp: float, ki: float, kd: float, a: float) -> dict:
    os_pct, ts, _, _, poles, zero = step_metrics(kp, ki, kd, a)
    return {'Kp': kp, 'Ki': ki, 'Kd': kd, 'A': a, 'overshoot_pct': os_pct, 'settling_s': ts,
            'closed_loop_poles': [[p.real, p.imag] for p in sorted(poles, key=lambda p: p.real)],
            'closed_loop_zero': zero}


def _fmt_poles(poles):
    return ', '.join(f'{re:.3g}{im:+.3g}j' if abs(im) > 1e-9 else f'{re:.3g}'
                     for re, im in poles)


def format_table(result: dict, title: str) -> str:
    lines = [title,
             f'{"axis":6} {"A [1/kg m]":>10} {"Kp":>8} {"Ki":>8} {"Kd":>7} '
             f'{"overshoot %":>11} {"settle 2% s":>11}  closed-loop poles | zero']
    for axis in AXES:
        r = result[axis]
        lines.append(f'{axis:6} {r["A"]:10.3f} {r["Kp"]:8.3f} {r["Ki"]:8.3f} {r["Kd"]:7.3f} '
                     f'{r["overshoot_pct"]:11.2f} {r["settling_s"]:11.3f}  '
                     f'{_fmt_poles(r["closed_loop_poles"])} | {r["closed_loop_zero"]:.3g}')
    return '\n'.join(lines)


def plot(result: dict, path: str, title: str):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4))
    t_max = 0.0
    for axis in AXES:
        r = result[axis]
        _, ts, t, y, _, _ = step_metrics(r['Kp'], r['Ki'], r['Kd'], r['A'])
        if t is None:
            continue
        t_max = max(t_max, min(t[-1], max(3.0, 2.0 * ts)))
        ax.plot(t, y, label=f'{axis}: Kp {r["Kp"]:.3g} Ki {r["Ki"]:.3g} Kd {r["Kd"]:.3g} '
                            f'({r["overshoot_pct"]:.1f} %, {r["settling_s"]:.2f} s)')
    ax.axhline(1.02, color='grey', lw=0.5, ls='--')
    ax.axhline(0.98, color='grey', lw=0.5, ls='--')
    ax.set_xlim(0, t_max or 5.0)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('angle / reference [-]')
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _parser():
    p = argparse.ArgumentParser(
        prog='pid_design',
        description='Pole-placement gains for the two-loop attitude PID, with the real '
                    'closed-loop step overshoot and settling time of G(s).')
    p.add_argument('--overshoot', type=float, default=10.0,
                   help='prototype overshoot [%%]; 0 = overdamped, uses --damping (default 10)')
    p.add_argument('--settling', type=float, default=0.75,
                   help='prototype 2%% settling time [s] (default 0.75)')
    p.add_argument('--third-pole-ratio', type=float, default=5.0,
                   help='third pole / largest |real part| of the pair (default 5)')
    p.add_argument('--damping', type=float, default=3.0,
                   help='damping ratio for --overshoot 0 (default 3: thesis design 2)')
    p.add_argument('--design', choices=['1', '2'],
                   help='thesis spec preset: 1 = 10%% / 0.75 s, 2 = no overshoot / 1.5 s')
    p.add_argument('--ixx', type=float, default=INERTIA['roll'], help='[kg m^2]')
    p.add_argument('--iyy', type=float, default=INERTIA['pitch'], help='[kg m^2]')
    p.add_argument('--izz', type=float, default=INERTIA['yaw'], help='[kg m^2]')
    p.add_argument('--arm', type=float, default=ARM, help='arm length l [m] (default 0.211)')
    p.add_argument('--a-scale', type=float, default=1.0,
                   help='A = a_scale * l / I (the thesis tables imply 1.05)')
    p.add_argument('--gains', type=float, nargs=3, metavar=('KP', 'KI', 'KD'),
                   help='evaluate these gains on every axis instead of designing')
    p.add_argument('--table', choices=sorted(TABLES),
                   help='evaluate the thesis gain table 3.3 or 3.4 instead of designing')
    p.add_argument('--json', action='store_true', help='print JSON instead of a table')
    p.add_argument('--plot', metavar='PNG', help='write the step responses to this PNG')
    return p


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    inertia = {'roll': args.ixx, 'pitch': args.iyy, 'yaw': args.izz}
    if min(inertia.values()) <= 0 or args.arm <= 0 or args.a_scale <= 0:
        print('pid_design: inertias, arm and a-scale must be positive', file=sys.stderr)
        return 2
    try:
        if args.gains or args.table:
            result = {}
            for axis in AXES:
                kp, ki, kd = args.gains or TABLES[args.table][axis]
                result[axis] = evaluate(kp, ki, kd,
                                        plant_gain(axis, args.arm, args.a_scale, inertia))
            title = (f'Evaluation of Table {args.table}' if args.table
                     else 'Evaluation of Kp {} Ki {} Kd {}'.format(*args.gains))
        else:
            spec = Spec(args.overshoot, args.settling, args.third_pole_ratio, args.damping)
            if args.design == '1':
                spec = Spec(10.0, 0.75, 5.0)
            elif args.design == '2':
                spec = Spec(0.0, 1.5, 5.0, 3.0)
            result = design(spec, args.arm, args.a_scale, inertia)
            title = (f'Design: overshoot {spec.overshoot_pct:g} %, settling '
                     f'{spec.settling_s:g} s, third pole x{spec.third_pole_ratio:g}'
                     + (f', damping {spec.damping:g}' if spec.overshoot_pct <= 0 else '')
                     + f'; poles {_fmt_poles(result["roll"]["design_poles"])}')
    except ValueError as exc:
        print(f'pid_design: {exc}', file=sys.stderr)
        return 2
    title += f' (A = {args.a_scale:g} * {args.arm:g} m / I)'
    if args.plot:
        plot(result, args.plot, title)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(format_table(result, title))
        print('overshoot and settling are the real step response of G(s), closed-loop zero '
              'included')
    return 0


if __name__ == '__main__':
    sys.exit(main())
