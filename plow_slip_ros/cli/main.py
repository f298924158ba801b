"""The ``plow-slip`` command line: a thin parser over command functions.

Each command validates its input, calls the core, prints and returns an exit code: 0 done,
1 the model found no equilibrium (status in the output), 2 bad input (one line on stderr).
"""
from __future__ import annotations

import argparse
import math
import sys
from typing import Any, Sequence

import yaml

from plow_slip_ros.errors import InputError, PlowSlipError

EXIT_OK, EXIT_NO_EQUILIBRIUM, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit 2."""

    def error(self, message: str) -> None:  # noqa: D102 - argparse API
        self.exit(EXIT_BAD_INPUT, f'{self.prog}: error: {message}\n')


# -- shared option groups ------------------------------------------------------------------
def _add_params(p: argparse.ArgumentParser) -> None:
    p.add_argument('--config', metavar='F', default='wheeled',
                   help='parameter file or preset name (wheeled, tracked) [wheeled]')
    p.add_argument('--set', metavar='NAME=VALUE', action='append', default=[],
                   help='override one model parameter, e.g. --set soil.right.mu_x=0.55')


def _add_load(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group('load on the tractor (MODEL.md §1)')
    g.add_argument('--hitch-force', nargs=2, type=float, metavar=('FX', 'FY'),
                   help='force on the tractor at the hitch [N] (draft: FX < 0)')
    g.add_argument('--hitch-point', nargs=2, type=float, metavar=('X', 'Y'),
                   help='hitch point K in base_link [m] (default hitch.x hitch.y)')
    g.add_argument('--hitch-torque', type=float, metavar='TZ', default=0.0,
                   help='torque about K [N m]')
    g.add_argument('--plow-force', type=float, metavar='P',
                   help="the paper's plow resultant P [N] with the plow.* parameters")


def _parse_overrides(items: Sequence[str]) -> dict[str, Any]:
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


def _params(args: argparse.Namespace):
    from plow_slip_ros.formats.params_file import load_params, preset_path
    return load_params(preset_path(args.config), _parse_overrides(args.set))


def _load(args: argparse.Namespace, params):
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


def state_to_dict(state) -> dict[str, Any]:
    """The JSON object of ``plow-slip solve`` for one state."""
    from plow_slip_ros.formats.files import finite_or_none as fin
    pole = state.pole
    return {
        'status': state.status,
        'message': state.message,
        'longitudinal_slip': fin(state.longitudinal_slip),
        'lateral_slip': fin(state.lateral_slip),
        'yaw_rate_per_speed': fin(state.yaw_rate_per_speed),
        'curvature': fin(state.curvature),
        'radius': fin(state.radius),
        'drift_angle': fin(state.drift_angle),
        'pole': None if pole is None else {'x': fin(pole[0]), 'y': fin(pole[1])},
        'side_loads': {k: float(v) for k, v in state.side_loads.items()},
        'traction_margin': fin(state.traction_margin),
        'residual_norm': fin(state.solver.residual_norm),
        'nfev': state.solver.nfev,
    }


def _feedforward_dict(params, load) -> dict[str, Any]:
    """The ``"feedforward"`` object of ``solve --json`` (MODEL.md §8)."""
    from plow_slip_ros.formats.files import finite_or_none as fin
    from plow_slip_ros.model import model_for
    from plow_slip_ros.model.steering import exact_feedforward
    ff = exact_feedforward(model_for(params), load)
    if not ff.success:
        return {'kind': ff.kind, 'value': None, 'heading_offset': None,
                'status': ff.state.status, 'message': ff.state.message}
    return {'kind': ff.kind, 'value': fin(ff.value), 'heading_offset': fin(ff.heading_offset),
            'status': ff.state.status, 'yaw_rate_per_speed': fin(ff.state.yaw_rate_per_speed)}


# -- commands --------------------------------------------------------------------------------
def cmd_solve(args: argparse.Namespace) -> int:
    """Solve the equilibrium for one load and print the slip state."""
    from plow_slip_ros.formats.files import dumps
    from plow_slip_ros.model import solve
    params = _params(args)
    load = _load(args, params)
    state = solve(params, load)
    out = state_to_dict(state)
    if args.feedforward:
        out['feedforward'] = _feedforward_dict(params, load)
    if args.json:
        print(dumps(out))
    else:
        print(f'status               {state.status} ({state.message})')
        if state.success:
            rad = 'inf' if math.isinf(state.radius) else f'{state.radius:.2f} m'
            pole = state.pole
            print(f'longitudinal slip    {state.longitudinal_slip:.5f}')
            print(f'lateral slip         {state.lateral_slip:.5f}')
            print(f'yaw rate per speed   {state.yaw_rate_per_speed:.6f} 1/m')
            print(f'curvature            {state.curvature:.6f} 1/m  (radius {rad})')
            print(f'drift angle          {math.degrees(state.drift_angle):.3f} deg')
            print('pole                 ' + ('none (straight)' if pole is None else
                                             f'({pole[0]:.2f}, {pole[1]:.2f}) m'))
            print(f'traction margin      {state.traction_margin:.3f}')
        print('side loads           ' + ', '.join(f'{k} {v:.0f} N'
                                                  for k, v in state.side_loads.items()))
        if args.feedforward:
            ff = out['feedforward']
            print(f"feed-forward         {ff['kind']} = {ff['value']}, heading offset "
                  f"{ff['heading_offset']} rad ({ff['status']})")
    return EXIT_OK if state.success else EXIT_NO_EQUILIBRIUM


def cmd_hodograph(args: argparse.Namespace) -> int:
    """Limit shear force over load directions (MODEL.md §6)."""
    from plow_slip_ros.formats.files import dumps, finite_or_none
    from plow_slip_ros.model.limits import LimitAnalysis
    params = _params(args)
    if args.directions < 4 or args.directions > 3600:
        raise InputError('--directions must be between 4 and 3600')
    point = tuple(args.point) if args.point else (params.hitch.x, params.hitch.y)
    if not all(math.isfinite(v) for v in point):
        raise InputError('--point must be finite')
    h = LimitAnalysis(params).hodograph(point, args.directions)
    if args.plot:
        from plow_slip_ros.tools import plots
        plots.save(plots.hodograph_figure([('P_max', h)], f'Hodograph, K = {point} m'),
                   args.plot)
    out = {'point': list(h.point), 'translational_limit': h.translational_limit,
           'samples': [{'direction': float(t), 'p_max': finite_or_none(p)}
                       for t, p in zip(h.directions, h.p_max)]}
    if args.json:
        print(dumps(out))
    else:
        print(f'load point K = ({point[0]:.3f}, {point[1]:.3f}) m; translational limit '
              f'G(mu - f) = {h.translational_limit:.0f} N')
        for t, p in zip(h.directions, h.p_max):
            print(f'{math.degrees(t):8.2f} deg  {p:10.0f} N')
    return EXIT_OK


def cmd_trajectory(args: argparse.Namespace) -> int:
    """Path of C at the constant slip state of one load (MODEL.md §7)."""
    from plow_slip_ros.formats.files import dumps, finite_or_none as fin
    from plow_slip_ros.model import solve
    from plow_slip_ros.model.trajectory import Pose2D, predict_path
    params = _params(args)
    if not (args.distance > 0 and math.isfinite(args.distance) and args.step > 0
            and args.distance / args.step <= 1e6):
        raise InputError('--distance must be > 0 and --step > 0 (at most 1e6 points)')
    state = solve(params, _load(args, params))
    out = state_to_dict(state)
    if not state.success:
        out['points'] = []
        print(dumps(out) if args.json else f'status {state.status}: {state.message}')
        return EXIT_NO_EQUILIBRIUM
    path = predict_path(state, Pose2D(), args.distance, args.step)
    if args.plot:
        from plow_slip_ros.tools import plots
        plots.save(plots.trajectory_figure(
            [(f'kappa = {state.curvature:.5f} 1/m', path)], 'Predicted uncontrolled path'),
            args.plot)
    out['points'] = [{'s': fin(s), 'x': fin(x), 'y': fin(y), 'theta': fin(t)}
                     for s, x, y, t in zip(path.s, path.x, path.y, path.theta)]
    if args.json:
        print(dumps(out))
    else:
        print(f'curvature {state.curvature:.6f} 1/m, drift {math.degrees(state.drift_angle):.3f}'
              ' deg')
        for s, x, y in zip(path.s, path.x, path.y):
            print(f'{s:8.2f} m  x {x:9.3f}  y {y:9.4f}')
    return EXIT_OK


def cmd_paper_figures(args: argparse.Namespace) -> int:
    """Fig. 4 and Fig. 5 analogues and the paper's claims checked."""
    from plow_slip_ros.tools.paper_claims import paper_figures
    result = paper_figures(args.out)
    for f in result['figures']:
        print(f'wrote {f}')
    for c in result['claims']:
        print(f"claim: {c['claim']}: reproduced = {c['reproduced']}")
    return EXIT_OK


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job on the shipped defaults, into ``--out``.

    1. the paper's Fig. 4 and Fig. 5 analogues and the claims check;
    2. a replay of the shipped ``wheeled_furrow`` bag through the node's processing: the
       output bag and its report;
    3. the closed-loop evaluation (tracker, AgOpenGPS integral, feed-forward): table, JSON
       and plot.
    """
    import shutil
    from pathlib import Path

    from plow_slip_ros.tools import evaluate as ev
    from plow_slip_ros.formats.files import atomic_path, dumps
    out = Path(args.out)
    rc = cmd_paper_figures(args)
    bag = Path(__file__).resolve().parents[2] / 'bags' / 'wheeled_furrow'
    if bag.is_dir():
        target = out / 'wheeled_furrow_replay'
        if target.exists():
            shutil.rmtree(target)   # the demo's own earlier output
        rc = rc or main(['replay', str(bag), '-o', str(target), '--report',
                         str(out / 'wheeled_furrow_replay.png')])
    else:
        print(f'plow-slip: warning: {bag} not found, replay skipped', file=sys.stderr)
    runs = ev.evaluate_runs(None)
    ev.plot(runs, out / 'evaluate.png')
    with atomic_path(out / 'evaluate.json') as tmp:
        tmp.write_text(dumps(runs.summary) + '\n', encoding='utf-8')
    print(ev._format_table(runs.summary))
    print(f'wrote {out / "evaluate.json"} and {out / "evaluate.png"}')
    return rc


def cmd_node(args: argparse.Namespace) -> int:
    """Run the ROS 2 node (arguments after ``node`` go to ROS, e.g. --ros-args ...)."""
    from plow_slip_ros.ros.node import main as node_main
    return node_main(['slip_node', *args.ros_args]) or EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``plow-slip``."""
    parser = _Parser(prog='plow-slip', description='Slip of an asymmetric plowing unit: the '
                     'quasi-static model of Troyanovskaya et al. (2021) and its tools.')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)
    p = sub.add_parser('solve', help='slip state for one load')
    _add_params(p)
    _add_load(p)
    p.add_argument('--feedforward', action='store_true',
                   help='also solve for the control that cancels the yaw (MODEL.md §8)')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_solve)
    p = sub.add_parser('hodograph', help='limit shear force over load directions')
    _add_params(p)
    p.add_argument('--point', nargs=2, type=float, metavar=('X', 'Y'),
                   help='load point K [m] (default: the hitch point)')
    p.add_argument('--directions', type=int, default=72)
    p.add_argument('--json', action='store_true')
    p.add_argument('--plot', metavar='FILE', help='write a PNG')
    p.set_defaults(func=cmd_hodograph)
    p = sub.add_parser('trajectory', help='predicted path at a constant load')
    _add_params(p)
    _add_load(p)
    p.add_argument('--distance', type=float, default=50.0, help='[m]')
    p.add_argument('--step', type=float, default=1.0, help='[m]')
    p.add_argument('--json', action='store_true')
    p.add_argument('--plot', metavar='FILE', help='write a PNG')
    p.set_defaults(func=cmd_trajectory)
    p = sub.add_parser('paper-figures', help="the paper's Fig. 4 and Fig. 5 analogues")
    p.add_argument('--out', default='out', metavar='DIR')
    p.set_defaults(func=cmd_paper_figures)
    p = sub.add_parser('demo', help='the main job on the shipped defaults, into --out')
    p.add_argument('--out', default='out', metavar='DIR')
    p.set_defaults(func=cmd_demo)
    from plow_slip_ros.cli import bags as bagcli
    from plow_slip_ros.tools import evaluate
    from plow_slip_ros.cli import replay as replay_cli
    bagcli.add_commands(sub)
    replay_cli.add_commands(sub)
    evaluate.add_commands(sub)
    p = sub.add_parser('node', help='run the ROS 2 node (slip_node)')
    p.add_argument('ros_args', nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_node)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``plow-slip``."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ['node']:   # everything after 'node' belongs to ROS (--ros-args ...)
        args = argparse.Namespace(func=cmd_node, ros_args=argv[1:])
    else:
        args = parser.parse_args(argv)
    try:
        return args.func(args)
    except BrokenPipeError:   # e.g. piped into head: not an error of the input
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except PlowSlipError as err:
        print(f'plow-slip: error: {err}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except (OSError, ValueError) as err:
        print(f'plow-slip: error: {err}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
