"""Parameter tables (pure Python): one table per node is the single source of its parameters.

A node declares its parameters from its table (quad_common.node.declare), the package's
YAML config and its README table are written from it (`yaml_text`, `markdown`), and a test
compares the shipped files with what the table gives, so defaults cannot disagree.

One convention in every package: its parameter module has `shipped(pkg_dir) -> Shipped` (the
files and README blocks its tables give); `scripts/write_params.py` rewrites them all, and the
package's test asserts `shipped_problems(shipped(pkg_dir)) == []`.
"""
from dataclasses import dataclass
import pathlib


@dataclass(frozen=True)
class Param:
    name: str
    default: object          # bool, int, float, str or a list of one of them
    description: str
    unit: str = ''           # '' = dimensionless or not a quantity
    range: tuple = None      # (lo, hi) for numbers, inclusive; None = any

    def check(self, value):
        """ValueError when value is outside the range or of another type than the default."""
        kind = type(self.default)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise ValueError(f'{self.name}: {value!r} is not of type {kind.__name__}')
        if self.range is not None and not self.range[0] <= value <= self.range[1]:
            raise ValueError(f'{self.name}: {value!r} outside [{self.range[0]}, '
                             f'{self.range[1]}]{" " + self.unit if self.unit else ""}')
        return value


def defaults(table):
    """{name: default} of a table (a sequence of Param)."""
    return {p.name: p.default for p in table}


def _yaml_value(v):
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, (list, tuple)):
        return '[' + ', '.join(_yaml_value(x) for x in v) + ']'
    if isinstance(v, str):
        return v if _plain_string(v) else repr(v)
    return repr(v)


_YAML_WORDS = ('true', 'false', 'yes', 'no', 'on', 'off', 'y', 'n', 'null')


def _plain_string(v):
    """Whether v reads back from YAML unquoted as this string (not a number, bool or null)."""
    return (bool(v) and (v[0].isalpha() or v[0] == '_') and v.replace('_', '').isalnum()
            and v.lower() not in _YAML_WORDS)


def yaml_text(node_name, table, header=''):
    """A ROS 2 parameter file holding every default of the table, one commented line each."""
    lines = [f'# {ln}' if ln else '#' for ln in header.splitlines()]
    lines += [f'/{node_name}:', '  ros__parameters:']
    for p in table:
        unit = f' [{p.unit}]' if p.unit else ''
        lines.append(f'    {p.name}: {_yaml_value(p.default)}  # {p.description}{unit}')
    return '\n'.join(lines) + '\n'


def markdown(table):
    """The table as Markdown rows: parameter | default | unit | range | meaning."""
    rows = ['| parameter | default | unit | range | meaning |', '|---|---|---|---|---|']
    for p in table:
        rng = f'{p.range[0]} … {p.range[1]}' if p.range is not None else ''
        rows.append(f'| `{p.name}` | `{_yaml_value(p.default)}` | {p.unit} | {rng} | '
                    f'{p.description} |')
    return '\n'.join(rows) + '\n'


def replace_block(text, begin, end, body):
    """text with what stands between the marker lines `begin` and `end` replaced by body;
    (new text, old body), or (text, None) when the markers are not there."""
    i = text.find(begin)
    j = text.find(end, i + len(begin)) if i >= 0 else -1
    if i < 0 or j < 0:
        return text, None
    old = text[i + len(begin):j]
    return text[:i + len(begin)] + body + text[j:], old


WRITE_COMMAND = 'scripts/write_params.py'


@dataclass(frozen=True)
class Shipped:
    """What a package's parameter tables give: whole files and README blocks."""
    files: tuple        # ((path, text), ...): config/*.yaml
    readme: pathlib.Path
    blocks: tuple       # ((begin marker, end marker, body), ...) in the README


def shipped_problems(shipped, write=False):
    """What differs between the files and the tables (empty: nothing); with write, the files
    are rewritten first."""
    problems = []
    for path, text in shipped.files:
        path = pathlib.Path(path)
        if write and (not path.exists() or path.read_text() != text):
            path.write_text(text)
        if path.read_text() != text:
            problems.append(f'{path.name} differs from its table')
    text = new = shipped.readme.read_text()
    for begin, end, body in shipped.blocks:
        new, old = replace_block(new, begin, end, body)
        if old is None:
            problems.append(f'{shipped.readme.name} has no {begin.strip()} ... {end.strip()} '
                            'block')
        elif old != body and not write:
            problems.append(f'{shipped.readme.name}: the {begin.strip()} table differs from '
                            'its table')
    if write and new != text:
        shipped.readme.write_text(new)
    return problems
