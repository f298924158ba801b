# Copyright 2026 plow_slip_ros maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""The README's generated parts: the command synopsis and the node parameter table.

Both are made from the code's own tables (the parser of :mod:`plow_slip_ros.cli.main`,
:data:`plow_slip_ros.pipeline.settings.NODE_PARAMETER_SPECS`, the read-only list of the node,
the presets' keys), so they cannot drift from it: ``test_cli.py`` checks that README.md holds
exactly what this module makes, between the markers ``<!-- generated: NAME -->`` and
``<!-- end: NAME -->``. After a change of the options or the parameters::

    python -m plow_slip_ros.cli.docs --write README.md
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import Any, Iterator, Mapping

#: The line length of the synopsis (the README's code blocks).
WIDTH = 99
ROOT = Path(__file__).resolve().parents[2]
PRESETS = ('wheeled', 'tracked')


def _usage(parser: argparse.ArgumentParser) -> str:
    """One command's usage without ``usage:``, ``[-h]`` and argparse's wrapping."""
    formatter = argparse.HelpFormatter(parser.prog, width=10_000)
    formatter.add_usage(parser.usage, parser._actions,  # noqa: SLF001 - argparse's API
                        parser._mutually_exclusive_groups)
    text = ' '.join(formatter.format_help().split())
    return text.removeprefix('usage: ').replace(' [-h]', '')


def _tokens(usage: str) -> list[str]:
    """The usage split at the spaces outside brackets (an option stays whole)."""
    out, depth, word = [], 0, ''
    for ch in usage:
        depth += (ch in '[(') - (ch in '])')
        if ch == ' ' and depth == 0:
            out.append(word)
            word = ''
        else:
            word += ch
    return out + [word] if word else out


def _wrap(usage: str, width: int = WIDTH, indent: str = '    ') -> list[str]:
    lines = ['']
    for token in _tokens(usage):
        if lines[-1].strip() and len(lines[-1]) + 1 + len(token) > width:
            lines.append(indent)
        lines[-1] += ('' if not lines[-1].strip() else ' ') + token
    return lines


def synopsis() -> str:
    """``plow-slip`` and every command with every option, wrapped at :data:`WIDTH`."""
    from plow_slip_ros.cli.main import COMMANDS, PROG
    lines = [f'{PROG} [--debug] COMMAND ...      (--debug: the traceback of an error)']
    for command in COMMANDS:
        if command.name == 'node':
            lines.append(f'{PROG} node --ros-args ...      (= slip_node; everything after '
                         "'node' goes to ROS)")
            continue
        parser = argparse.ArgumentParser(prog=f'{PROG} {command.name}')
        command.add_arguments(parser)
        lines += _wrap(_usage(parser))
    return '\n'.join(lines)


def _flat(tree: Mapping[str, Any], prefix: str = '') -> Iterator[str]:
    for key, value in tree.items():
        if isinstance(value, Mapping):
            yield from _flat(value, f'{prefix}{key}.')
        else:
            yield f'{prefix}{key}'


def preset_keys(name: str) -> set[str]:
    """The parameter names a shipped preset (config/NAME.yaml) sets."""
    import yaml
    data = yaml.safe_load((ROOT / 'config' / f'{name}.yaml').read_text(encoding='utf-8'))
    return set(_flat(data['/**']['ros__parameters']))


def _cell(text: str) -> str:
    return text.replace('|', '\\|')


def _range(spec: Any) -> str:
    if spec.choices:
        return ', '.join(f'`{c}`' for c in spec.choices)
    if spec.low is None and spec.high is None:
        return ''
    return f'{spec.low:g} .. {spec.high:g}'


def node_parameter_table() -> str:
    """The node's own parameters as Markdown: default, unit, range, presets, read-only."""
    from plow_slip_ros.pipeline.settings import NODE_PARAMETER_SPECS
    from plow_slip_ros.ros.parameters import READ_ONLY
    in_presets = set.intersection(*(preset_keys(p) for p in PRESETS))
    rows = ['| parameter | default | unit | range | in the presets | read-only | meaning |',
            '|---|---|---|---|---|---|---|']
    for name, spec in NODE_PARAMETER_SPECS.items():
        default = spec.default
        shown = (str(default).lower() if isinstance(default, bool) else
                 f"'{default}'" if isinstance(default, str) else f'{default:g}')
        rows.append(f"| `{name}` | {_cell(shown)} | {_cell(spec.unit or '-')} | "
                    f"{_cell(_range(spec))} | {'yes' if name in in_presets else '-'} | "
                    f"{'yes' if name in READ_ONLY else '-'} | "
                    f'{_cell(" ".join(spec.description.split()))} |')
    return '\n'.join(rows)


#: The generated parts of README.md: marker name -> (function, fenced as a code block).
PARTS = {'synopsis': (synopsis, True), 'node-parameters': (node_parameter_table, False)}


def render(name: str) -> str:
    """The text between the markers of part ``name`` (with its code fence if it has one)."""
    make, fenced = PARTS[name]
    body = make()
    return f'```\n{body}\n```' if fenced else body


def _pattern(name: str) -> re.Pattern[str]:
    return re.compile(rf'<!-- generated: {name} -->\n(.*?)\n?<!-- end: {name} -->', re.S)


def current(text: str, name: str) -> str | None:
    """The part ``name`` as README ``text`` holds it (None: no markers)."""
    m = _pattern(name).search(text)
    return None if m is None else m.group(1)


def update(text: str) -> str:
    """README ``text`` with every generated part made anew."""
    for name in PARTS:
        text = _pattern(name).sub(lambda m, n=name: f'<!-- generated: {n} -->\n{render(n)}\n'
                                  f'<!-- end: {n} -->', text)
    return text


def main(argv: list[str] | None = None) -> int:
    """Print the generated parts, or ``--write README.md`` to update them in place."""
    p = argparse.ArgumentParser(prog='python -m plow_slip_ros.cli.docs')
    p.add_argument('--write', metavar='README', help='update the parts of this file')
    args = p.parse_args(argv)
    if args.write:
        path = Path(args.write)
        path.write_text(update(path.read_text(encoding='utf-8')), encoding='utf-8')
        return 0
    for name in PARTS:
        print(f'<!-- generated: {name} -->\n{render(name)}\n<!-- end: {name} -->\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
