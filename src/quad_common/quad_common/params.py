"""Parameter tables (pure Python): one table per node is the single source of its parameters.

A node declares its parameters from its table (quad_common.node.declare), the package's
YAML config and its README table are written from it (`yaml_text`, `markdown`), and a test
compares the shipped files with what the table gives, so defaults cannot disagree.
"""
from dataclasses import dataclass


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


def check_block(path, begin, end, body, write=False):
    """None when the file at path holds body between the marker lines, else what is wrong;
    with write, the block is rewritten first (e.g. QUAD_WRITE_PARAMS=1 in a package's test)."""
    text, old = replace_block(path.read_text(), begin, end, body)
    if old is None:
        return f'{path.name} has no {begin.strip()} ... {end.strip()} block'
    if write:
        path.write_text(text)
        old = body
    return None if old == body else f'{path.name}: the parameter table differs from the table'
