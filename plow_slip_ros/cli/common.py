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
"""What the command modules of ``plow-slip`` share: the parser, option groups, exit codes.

A command is a :class:`Command` (name, help, the function that adds its arguments, the
function that runs it); :mod:`plow_slip_ros.cli.main` holds the table of them and the one
error handler. A command function validates its input, calls the core, prints and returns an
exit code; it raises a :class:`~plow_slip_ros.errors.PlowSlipError` for bad input, and
translates an ``OSError`` on a path the user named with :func:`user_path`.
"""
from __future__ import annotations

import argparse
import contextlib
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

from plow_slip_ros.errors import InputError

#: Exit codes: done; the model found no equilibrium (``solve``, ``trajectory``); bad input;
#: interrupted by SIGINT (128 + 2).
EXIT_OK, EXIT_NO_EQUILIBRIUM, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
#: Exit code of an internal error (a bug: any exception that is not a PlowSlipError).
EXIT_INTERNAL = 1


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit 2."""

    def error(self, message: str) -> None:  # noqa: D102 - argparse API
        self.exit(EXIT_BAD_INPUT, f'{self.prog}: error: {one_line(message)}\n')


@dataclass(frozen=True)
class Command:
    """One ``plow-slip`` command.

    Attributes:
        name: The word on the command line.
        help: One line for ``plow-slip --help``.
        add_arguments: Adds the command's options to its (sub-)parser.
        run: ``run(args) -> exit code``.
        description: Longer text for ``plow-slip NAME --help`` (None: none).
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str | None = None

    def add_to(self, subparsers: Any) -> argparse.ArgumentParser:
        """Add this command to ``subparsers`` (of a :class:`Parser`); return its parser."""
        p = subparsers.add_parser(self.name, help=self.help, description=self.description)
        self.add_arguments(p)
        p.set_defaults(func=self.run)
        return p

    def parse(self, argv: Sequence[str]) -> argparse.Namespace:
        """The arguments of this command alone (``argv`` without the command name)."""
        p = Parser(prog=f'plow-slip {self.name}', description=self.description)
        self.add_arguments(p)
        p.set_defaults(func=self.run)
        return p.parse_args(list(argv))


def one_line(text: object) -> str:
    """``text`` with every run of white space (newlines included) made one space."""
    return ' '.join(str(text).split())


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {value}')
    return value


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``--set NAME=VALUE`` items as ``{name: value}``, each value read as YAML.

    Raises:
        InputError: An item has no ``=`` or no name.
    """
    import yaml   # here: not on the start-up of every command
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition('=')
        if not sep or not name:
            raise InputError(f'--set expects NAME=VALUE, got {item!r}')
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            value = text
        out[name.strip()] = value
    return out


@contextlib.contextmanager
def user_path(option: str, path: object) -> Iterator[None]:
    """Turn an ``OSError`` on a path the user gave into an :class:`InputError` (exit 2).

    Args:
        option: The option that named the path, for the message (e.g. ``--plot``).
        path: The path as given.
    """
    try:
        yield
    except BrokenPipeError:   # stdout closed by the reader: not the user's path
        raise
    except OSError as err:
        reason = err.strerror or str(err)
        where = f' ({err.filename})' if err.filename and str(err.filename) != str(path) \
            else ''
        raise InputError(f'{option} {path}: {reason}{where}') from err


# -- option groups -----------------------------------------------------------------------
def add_overrides(p: argparse.ArgumentParser, help_text: str) -> None:
    """``--set NAME=VALUE`` (repeatable); read it with :func:`parse_overrides`."""
    p.add_argument('--set', metavar='NAME=VALUE', action='append', default=[], help=help_text)


def add_params(p: argparse.ArgumentParser) -> None:
    """``--config F`` (parameter file or preset) and ``--set`` for the model parameters."""
    p.add_argument('--config', metavar='F', default='wheeled',
                   help='parameter file or preset name (wheeled, tracked) [wheeled]')
    add_overrides(p, 'override one model parameter, e.g. --set soil.right.mu_x=0.55')


def add_load(p: argparse.ArgumentParser) -> None:
    """The load on the tractor: ``--hitch-force/-point/-torque`` or ``--plow-force``."""
    g = p.add_argument_group('load on the tractor (docs/model.md §1)')
    g.add_argument('--hitch-force', nargs=2, type=float, metavar=('FX', 'FY'),
                   help='force on the tractor at the hitch [N] (draft: FX < 0)')
    g.add_argument('--hitch-point', nargs=2, type=float, metavar=('X', 'Y'),
                   help='hitch point K in base_link [m] (default hitch.x hitch.y)')
    g.add_argument('--hitch-torque', type=float, metavar='TZ', default=0.0,
                   help='torque about K [N m]')
    g.add_argument('--plow-force', type=float, metavar='P',
                   help="the paper's plow resultant P [N] with the plow.* parameters")


def params_from_args(args: argparse.Namespace):
    """The model parameters of :func:`add_params`' options."""
    from plow_slip_ros.formats.params_file import preset_path
    from plow_slip_ros.pipeline.config import load_params
    return load_params(preset_path(args.config), parse_overrides(args.set))


def load_from_args(args: argparse.Namespace, params):
    """The :class:`~plow_slip_ros.model.HitchLoad` of :func:`add_load`'s options.

    Raises:
        InputError: No load, both kinds of load, or ``--hitch-point`` with ``--plow-force``.
    """
    from plow_slip_ros.model import HitchLoad
    if args.plow_force is not None and args.hitch_force is not None:
        raise InputError('give either --plow-force or --hitch-force, not both')
    if args.plow_force is not None:
        if args.hitch_point is not None:
            raise InputError('--hitch-point does not go with --plow-force (it acts at plow.x, '
                             'plow.y)')
        return HitchLoad.plow(params, args.plow_force)
    if args.hitch_force is None:
        raise InputError('give the load: --hitch-force FX FY or --plow-force P')
    point = args.hitch_point
    if point is None:
        point = (params.hitch.x, params.hitch.y)
    return HitchLoad(force=tuple(args.hitch_force), point=tuple(point),
                     torque=args.hitch_torque)
