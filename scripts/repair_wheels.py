"""Rewrite the wheel-builder paths baked into the ROS wheels' exported CMake files.

The ros-jazzy-* wheels export CMake targets whose include directories point at the machine
that built them (/opt/python/cp311-cp311/...). rosidl_generate_interfaces() then fails with
"Imported target ... includes non-existent path". This rewrites those two paths to this
interpreter's include directory and numpy's include directory. Idempotent.
"""
import pathlib
import sys
import sysconfig

import numpy

OLD_PY = '/opt/python/cp311-cp311/include/python3.11'
OLD_NP = '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include'


def main() -> int:
    prefix = pathlib.Path(sys.prefix)
    new_py = sysconfig.get_paths()['include']
    new_np = numpy.get_include()
    changed = 0
    for path in (prefix / 'share').rglob('*.cmake'):
        text = path.read_text()
        if OLD_PY not in text and OLD_NP not in text:
            continue
        # numpy path first: it does not contain OLD_PY, but be explicit about the order.
        path.write_text(text.replace(OLD_NP, new_np).replace(OLD_PY, new_py))
        changed += 1
    print(f'repair_wheels: {changed} CMake file(s) rewritten')
    return 0


if __name__ == '__main__':
    sys.exit(main())
