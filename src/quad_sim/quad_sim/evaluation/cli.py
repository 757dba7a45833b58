"""evaluate: statistics, plots and TUM trajectories of recorded flights.

    evaluate BAG [BAG ...] --out DIR [--skip S] [--settle S] [--no-plots]
             [--name NAME ...] [--merge]

Each bag is one experiment (named after its directory unless --name is given). Writes
DIR/report.json, DIR/summary.md, DIR/plots/*.png and DIR/tum/*.tum (for evo). --merge adds
to an existing DIR/report.json instead of replacing it.
"""
import argparse
import json
import pathlib
import sys

from .flight_log import read_flight
from .report import evaluate, plot, plot_relative, write_report, write_tum
from ..bag.common import BagError


def main(argv=None):
    p = argparse.ArgumentParser(prog='evaluate', description=__doc__.split('\n')[0])
    p.add_argument('bags', nargs='+')
    p.add_argument('--out', required=True, help='output directory')
    p.add_argument('--name', nargs='+', help='experiment names, one per bag')
    p.add_argument('--skip', type=float, default=1.0,
                   help='seconds at the start left out of the error statistics')
    p.add_argument('--settle', type=float, default=2.0,
                   help='seconds after each reference change left out of control statistics')
    p.add_argument('--control-from', type=float, default=0.0,
                   help='seconds after the start from which the control statistics count '
                        '(e.g. the take-off of a flight that starts on the ground)')
    p.add_argument('--no-plots', action='store_true')
    p.add_argument('--merge', action='store_true', help='add to an existing report.json')
    args = p.parse_args(argv)
    if args.name and len(args.name) != len(args.bags):
        p.error('--name needs one name per bag')
    out = pathlib.Path(args.out)
    reports = {}
    if args.merge and (out / 'report.json').is_file():
        reports = json.loads((out / 'report.json').read_text()).get('experiments', {})
    try:
        for i, bag in enumerate(args.bags):
            name = args.name[i] if args.name else None
            log = read_flight(bag, name=name)
            rep = evaluate(log, skip_s=args.skip, settle_s=args.settle,
                           control_from_s=args.control_from)
            write_tum(log, out / 'tum')
            if not args.no_plots:
                rep['plots'] = [str(f) for f in plot(log, rep, out / 'plots')]
                rel = plot_relative(log, rep, out / 'plots')
                for e in rep['estimators'].values():
                    if rel is not None and 'relative_attitude' in e:
                        e['relative_attitude']['plot'] = str(rel)
            reports[log.name] = rep
    except BagError as exc:
        print(f'evaluate: {exc}', file=sys.stderr)
        return 1
    rj, md = write_report(reports, out)
    print(f'evaluate: wrote {rj} and {md}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
