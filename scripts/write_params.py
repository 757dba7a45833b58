#!/usr/bin/env python3
"""Rewrite every file written from the parameter tables: each package's config/*.yaml and the
parameter tables of its README (quad_common.params: `shipped(pkg_dir)` in the package's
parameter module), from the tables of the source tree. Edit a table, then run this; the
packages' tests fail until the files agree.

    source scripts/env.sh
    scripts/write_params.py [--check]     (--check: only say what differs; exit 1 if anything)
"""
import importlib
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
MODULES = {'quad_attitude': 'quad_attitude.parameters',
           'quad_mavlink_bridge': 'quad_mavlink_bridge.parameters',
           'quad_sim': 'quad_sim.sim_params',
           'quad_vslam': 'quad_vslam.params'}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv not in ([], ['--check']):
        print(__doc__, file=sys.stderr)
        return 2
    # the tables of the source tree (not of an installed copy that may be older)
    sys.path[:0] = [str(ROOT / 'src' / pkg) for pkg in ('quad_common', *MODULES)]
    from quad_common.params import shipped_problems
    write = argv != ['--check']
    problems = []
    for pkg, module in MODULES.items():
        shipped = importlib.import_module(module).shipped(ROOT / 'src' / pkg)
        before = {p: p.read_text() for p, _ in shipped.files if p.exists()}
        before[shipped.readme] = shipped.readme.read_text()
        found = shipped_problems(shipped, write=write)
        problems += [f'{pkg}: {p}' for p in found]
        if write:
            for path, old in before.items():
                if path.read_text() != old:
                    print(f'rewrote {path.relative_to(ROOT)}')
    for p in problems:
        print(p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main())
