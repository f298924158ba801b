"""What the hitch force contributes: the feed-forward's correction split into its parts.

    PYTHONPATH=. python bench/feedforward_anatomy.py [--scenario NAME] [--seed N]
        [--tuning FILE] [--out PNG] [--json]

runs one closed-loop pass of the feed-forward and one of the model-free yaw-rate observer,
each at its tuned parameters (``--tuning``, default the shipped
``bench/results/evaluate_tuning.json``), and splits the feed-forward's steering correction c
into the model's part c_ff = c - r (what the hitch force predicts) and the residual
observer's r (docs/model.md §8), beside the yaw-rate observer's d (no hitch sensor). It prints
their means and standard deviations before and after the scenario's event (the soil change
or the draft step; the whole pass when it has none, the plow-in's first 10 m left out), the
correlation of c_ff with the steering the yaw-rate observer finds (d) and the RMS at C of
both, and writes the figure (``--out``, default ``out/feedforward_anatomy.png``).

If c_ff tracked what the tractor needs, the observer's r would stay near zero and c would
lead d; on a plant where the need moves with what the force does not see (the soil under the
wheels), r carries it and c is d.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ROOT / 'bench' / 'results' / 'evaluate_tuning.json'
PLOW_IN = 10.0     # [m] left out of the statistics: the plow is being lowered


def run_pass(scenario: Any, controller: str, seed: int, settings: Any, length: float
             ) -> dict[str, np.ndarray]:
    """One pass; per control step: along [m], cross-track at C [m], c, r [rad] (NaN on the
    feed-forward's invalid cycles)."""
    from plow_slip_ros.sim import run
    from plow_slip_ros.tools.controllers import FeedForward
    from plow_slip_ros.tools.evaluate import make_driver, pass_duration
    driver = make_driver(controller, scenario, settings)
    rows: list[tuple[float, float, float]] = []
    command = driver.command

    def logged(t: float, m: Any) -> float:
        out = command(t, m)
        if isinstance(driver, FeedForward):
            last = driver.last_output
            if last is None or not last.valid:    # zero correction: no parts to split
                c = r = math.nan
            else:
                c, r = driver.value_of(last), driver.processor.observer_residual[0]
        else:
            c, r = driver.disturbance, 0.0
        rows.append((t, c, r))
        return out

    driver.command = logged   # type: ignore[method-assign]
    result = run(scenario, pass_duration(scenario, length), int(seed), driver)
    along, cross = scenario.ab_line.along_and_cross(result.pose[:, 0], result.pose[:, 1])
    log = np.array(rows, dtype=float)
    t = np.asarray(result.time, dtype=float)
    return {'along': np.interp(log[:, 0], t, along), 'cross': np.interp(log[:, 0], t, cross),
            'c': log[:, 1], 'r': log[:, 2]}


def _stats(values: np.ndarray) -> dict[str, float]:
    return {'mean': float(np.nanmean(values)), 'sd': float(np.nanstd(values))}


def anatomy(scenario_name: str, seed: int, tuning: Path, length: float) -> dict[str, Any]:
    """Both passes and their statistics (radians and metres)."""
    from plow_slip_ros.errors import InputError
    from plow_slip_ros.sim import get_scenario
    from plow_slip_ros.tools.evaluate import scenario_events
    from plow_slip_ros.tools.tuning import settings_from
    try:
        entry = json.loads(tuning.read_text(encoding='utf-8'))['entries'][-1]
    except (OSError, ValueError, KeyError, IndexError) as err:
        raise InputError(f'{tuning}: not a tuning cache ({err})') from None
    try:
        sc = get_scenario(scenario_name)
    except ValueError as err:
        raise InputError(str(err)) from None
    settings = settings_from(entry).get(sc.kind)
    if settings is None:
        raise InputError(f'{tuning}: no tuning of the {sc.kind} controllers')
    ff = run_pass(sc, 'feedforward', seed, settings, length)
    yaw = run_pass(sc, 'yaw_observer', seed, settings, length)
    events = {k: v for k, v in scenario_events(sc).items() if k != 'plow_in'}
    split = min(events.values()) if events else None
    # the yaw observer's d on the feed-forward's time base (both step at the same rate)
    n = min(len(ff['c']), len(yaw['c']))
    keep = (ff['along'][:n] >= PLOW_IN) & (ff['along'][:n] <= length)
    parts = {'c_ff': ff['c'][:n] - ff['r'][:n], 'r': ff['r'][:n], 'c': ff['c'][:n],
             'd_yaw': yaw['c'][:n]}
    phases: dict[str, Any] = {}
    for phase, mask in ((('before', keep & (ff['along'][:n] < split)),
                         ('after', keep & (ff['along'][:n] >= split)))
                        if split is not None else (('pass', keep),)):
        both = mask & np.isfinite(parts['c_ff'])
        if np.count_nonzero(both) < 2:
            continue      # a pass too short to reach the event
        phases[phase] = {k: _stats(v[mask]) for k, v in parts.items()}
        phases[phase]['corr_c_ff_d_yaw'] = float(np.corrcoef(parts['c_ff'][both],
                                                             parts['d_yaw'][both])[0, 1])
        phases[phase]['invalid_cycles'] = int(np.count_nonzero(mask & ~both))
    rms = {}
    for name, p in (('feedforward', ff), ('yaw_observer', yaw)):
        w = (p['along'] >= 0.0) & (p['along'] <= length)
        rms[name] = float(np.sqrt(np.mean(p['cross'][w] ** 2)))
    return {'scenario': sc.name, 'seed': int(seed), 'event_at': split, 'phases': phases,
            'rms_c': rms, 'tuned': {'observer_time_constant': settings.observer_time_constant,
                                    'yaw_time_constant': settings.yaw_time_constant},
            'series': {'feedforward': ff, 'yaw_observer': yaw}}


def plot(result: dict[str, Any], path: Path) -> None:
    """Error at C of both, then c_ff, r, c and the yaw observer's d along the pass."""
    from plow_slip_ros.tools import plots
    plt = plots.plt
    ff, yaw = result['series']['feedforward'], result['series']['yaw_observer']
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(12, 7), sharex=True)
    for name, p, colour in (('feedforward', ff, 'tab:blue'), ('yaw_observer', yaw, 'tab:red')):
        top.plot(p['along'], 100 * p['cross'], color=colour, lw=0.8,
                 label=f"{name} (RMS {100 * result['rms_c'][name]:.2f} cm)")
    top.set_ylabel('cross-track at C [cm]')
    bottom.plot(ff['along'], np.degrees(ff['c'] - ff['r']), color='tab:orange', lw=0.8,
                label='c_ff: the model, from the hitch force')
    bottom.plot(ff['along'], np.degrees(ff['r']), color='tab:green', lw=0.8,
                label='r: the residual observer')
    bottom.plot(ff['along'], np.degrees(ff['c']), color='tab:blue', lw=0.8,
                label='c = c_ff + r: the feed-forward')
    bottom.plot(yaw['along'], np.degrees(yaw['c']), color='tab:red', lw=0.8, ls='--',
                label='d: the yaw-rate observer (no hitch sensor)')
    bottom.set_ylabel('steering correction [deg]')
    bottom.set_xlabel('distance along the line [m]')
    for ax in (top, bottom):
        if result['event_at'] is not None:
            ax.axvline(result['event_at'], color='0.6', ls='--', lw=0.7)
        ax.axhline(0.0, color='k', lw=0.4)
        ax.legend(fontsize=8, loc='upper left')
    top.set_title(f"{result['scenario']}, seed {result['seed']}: what the force contributes "
                  f"(feed-forward τ {result['tuned']['observer_time_constant']:g} s, yaw "
                  f"observer τ {result['tuned']['yaw_time_constant']:g} s)", fontsize=9)
    fig.tight_layout()
    plots.save(fig, path)


def main(argv: list[str]) -> int:
    """Run, print, plot."""
    from plow_slip_ros.errors import PlowSlipError
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--scenario', default='field_wheeled_soil_change')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--length', type=float, default=300.0)
    ap.add_argument('--tuning', type=Path, default=SHIPPED)
    ap.add_argument('--out', type=Path, default=ROOT / 'out' / 'feedforward_anatomy.png')
    ap.add_argument('--json', action='store_true')
    args = ap.parse_args(argv)
    try:
        result = anatomy(args.scenario, args.seed, args.tuning, args.length)
        plot(result, args.out)
    except PlowSlipError as err:
        print(f'feedforward_anatomy: {err}', file=sys.stderr)
        return 2
    summary = {k: v for k, v in result.items() if k != 'series'}
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{summary['scenario']} seed {summary['seed']}: RMS at C feed-forward "
          f"{100 * summary['rms_c']['feedforward']:.2f} cm, yaw-rate observer "
          f"{100 * summary['rms_c']['yaw_observer']:.2f} cm")
    for phase, st in summary['phases'].items():
        cells = '  '.join(f"{k} {math.degrees(v['mean']):+.2f} ± {math.degrees(v['sd']):.2f}°"
                          for k, v in st.items() if isinstance(v, dict))
        print(f"  {phase:6s} {cells}  corr(c_ff, d) {st['corr_c_ff_d_yaw']:+.2f}  "
              f"invalid steps {st['invalid_cycles']}")
    print(f'figure: {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
