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
"""The ``plow-slip`` command line: the table of commands, the parser and one error handler.

Exit codes: 0 done; 1 ``solve`` / ``trajectory`` found no equilibrium (the status is in the
output); 2 bad input: the package's own errors (:class:`~plow_slip_ros.errors.PlowSlipError`)
and argparse errors, one line on stderr; 130 interrupted (Ctrl-C), 143 / 129 ended by SIGTERM /
SIGHUP in a long command (:mod:`plow_slip_ros.cli.signals`; ``play``: 0). Any other exception is a
bug: exit 1 with one line ``plow-slip: internal error: ...``; ``plow-slip --debug ...``
prints the traceback as well. A broken pipe on stdout (``| head``) ends quietly with 0; an
output that cannot be written (stdout ``> /dev/full``, a full disk) is one line, exit 2.
"""
from __future__ import annotations

import argparse
import errno
import os
import sys
from typing import Sequence

from plow_slip_ros.cli import (
    bags, batch, calibrate, evaluate, figures, foxglove, model, node, replay, signals)
from plow_slip_ros.cli.common import (
    EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_OK, Command, Parser, one_line)
from plow_slip_ros.errors import PlowSlipError

#: The commands of ``plow-slip``, in the order of ``plow-slip --help``.
COMMANDS: tuple[Command, ...] = (
    model.SOLVE, model.HODOGRAPH, model.TRAJECTORY,
    figures.PAPER_FIGURES, figures.DEMO,
    bags.SIMULATE, bags.PLAY,
    replay.REPLAY, batch.BATCH, calibrate.CALIBRATE,
    evaluate.EVALUATE,
    foxglove.FOXGLOVE_LAYOUT,
    node.NODE,
)
PROG = 'plow-slip'


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``plow-slip``: ``--debug`` and one sub-parser per command.

    Args:
        only: Build the options of this command alone; the others get their name and help
            line (all ``plow-slip --help`` shows) but no options, so that a call does not
            import what the other commands' options need. None: every command in full.
    """
    parser = Parser(prog=PROG, description='Slip of an asymmetric plowing unit: the '
                    'quasi-static model of Troyanovskaya et al. (2021) and its tools.')
    parser.add_argument('--debug', action='store_true',
                        help='print the traceback of an error')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=Parser)
    for command in COMMANDS:
        if only is None or command.name == only:
            command.add_to(sub)
        else:
            sub.add_parser(command.name, help=command.help, description=command.description)
    return parser


def parse(argv: Sequence[str]) -> argparse.Namespace:
    """The arguments of one ``plow-slip`` call (raises SystemExit on a parse error).

    Everything after ``node`` belongs to ROS (``--ros-args ...``) and is not parsed here.
    """
    argv = list(argv)
    head = 1 if argv[:1] == ['--debug'] else 0
    if argv[head:head + 1] == [node.NODE.name]:
        return argparse.Namespace(command=node.NODE.name, func=node.NODE.run,
                                  ros_args=argv[head + 1:], debug=bool(head))
    # only the called command's options (none for --help or an unknown word: argparse's error)
    return build_parser(argv[head] if len(argv) > head else '').parse_args(argv)


def run(args: argparse.Namespace) -> int:
    """Run the command of ``args``; the one error handler of ``plow-slip``."""
    try:
        code = args.func(args)
        sys.stdout.flush()    # a full stdout fails here, not in the interpreter's exit
        return code
    except BrokenPipeError:   # e.g. piped into head: not an error of the input
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except OSError as err:
        if err.errno not in WRITE_ERRNOS:
            return _internal_error(args, err)
        if _is_file(sys.stdout):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        print(f'{PROG}: error: cannot write the output: {err.strerror or err}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as err:
        return signals.exit_code(err)
    except PlowSlipError as err:
        if args.debug:
            import traceback
            traceback.print_exc()
        print(f'{PROG}: error: {one_line(err)}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as err:  # noqa: BLE001 - anything else is a bug: say so in one line
        return _internal_error(args, err)


#: OS errors of a write that the machine refused (stdout on /dev/full, a full disk, a quota):
#: not a bug.
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO})


def _is_file(stream: object) -> bool:
    try:
        stream.fileno()   # type: ignore[attr-defined]
    except (AttributeError, OSError, ValueError):
        return False
    return True


def _internal_error(args: argparse.Namespace, err: Exception) -> int:
    if args.debug:
        import traceback
        traceback.print_exc()
    hint = '' if args.debug else ' (run with --debug for the traceback)'
    print(f'{PROG}: internal error: {type(err).__name__}: {one_line(err)}{hint}',
          file=sys.stderr)
    return EXIT_INTERNAL


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``plow-slip``: parse ``argv`` (default ``sys.argv[1:]``), run, exit code."""
    try:
        args = parse(sys.argv[1:] if argv is None else argv)
    except SystemExit as exc:   # argparse: --help (0) or a one-line error (2)
        if exc.code is None or isinstance(exc.code, int):
            return exc.code or EXIT_OK
        return EXIT_BAD_INPUT
    return run(args)


if __name__ == '__main__':
    sys.exit(main())
