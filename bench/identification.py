"""The identified draft slope against the plant's true steady slope, and the actuator fit.

Slope: per scenario and seed, one closed-loop pass of the feed-forward (the residual observer
at tau 0.1 s with its actuator model, ``identification.enabled``; a hitch dynamometer) on the
field plant; every 0.5 s the simulator's :class:`~plow_slip_ros.sim.steady.PlantView` gives the
true steady need and its slope d(need)/dD (never seen by the node). At each evaluation point
(x = 100 m of plowing; on the wet patch also 100 m into the patch, x = 250 m) it prints the
node's slope b and its std beside

- ``local``: the mean of the plant's d(need)/dD over the plowing so far (from x = 5 m, or
  from the patch's start), the issue's "true steady slope";
- ``regression``: the least-squares slope of the plant's steady need on its draft over the
  same samples: what the draft's variation along the pass shows of the slope (the soil
  strength moves the draft and the tyres' grip together, so it differs from ``local``).

Actuator: :func:`~plow_slip_ros.tools.actuator_fit.fit_actuator` on the commanded and the
measured steering (``joint_states``, 0.5 mrad noise) of a calibration manoeuvre (command steps
on the plant's valve: the presets' ``actuator.*``) and of a closed-loop pass of the
feed-forward (small commands: the dead band and play dominate). The simulator's valve: 100 ms,
0.2 s (wheeled) / 0.25 s (crawler), 0.5 /s, plus a dead band and play the node's model does not
have.

Usage: ``.venv/bin/python bench/identification.py [--seeds 1 2 3] [--actuator] [--json]``.
"""
from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from plow_slip_ros.sim import get_scenario, run
from plow_slip_ros.sim.steady import SteadyStateError
from plow_slip_ros.tools.actuator_fit import fit_actuator
from plow_slip_ros.tools.evaluate import ControllerSettings, make_driver

SCENARIOS = ('field_wheeled_furrow', 'field_wheeled_wet_patch', 'field_wheeled_rigid_plow')
#: (label, window start x [m], evaluation x [m]) per scenario
POINTS = {'field_wheeled_furrow': (('100 m', 5.0, 100.0),),
          'field_wheeled_rigid_plow': (('100 m', 5.0, 100.0),),
          'field_wheeled_wet_patch': (('100 m', 5.0, 100.0), ('patch +100 m', 150.0, 250.0))}
DEG_PER_KN = 180.0 / math.pi * 1000.0   # [deg/kN per rad/N]
NODE = {'identification.enabled': True, 'observer.actuator_model': True}


def slope_run(name: str, seed: int, overrides: dict | None = None,
              points: tuple | None = None) -> list[dict]:
    """One pass; the node's slope and the plant's at each evaluation point.

    ``points``: (label, window start x, evaluation x) tuples; default :data:`POINTS`.
    """
    sc = get_scenario(name)
    points = POINTS[name] if points is None else points
    settings = ControllerSettings(observer_time_constant=0.1,
                                  node_overrides={**NODE, **(overrides or {})})
    driver = make_driver('feedforward', sc, settings)
    samples: list[tuple[float, float, float, float]] = []   # x, draft, need, slope
    results: list[dict] = []
    pending = list(points)

    def on_sample(smp) -> None:
        if pending and smp.x >= pending[0][2]:
            label, start, end = pending.pop(0)
            est = driver.processor.draft_estimate
            a = np.array([s for s in samples if start <= s[0] <= end])
            b_reg = float(np.polyfit(a[:, 1], a[:, 2], 1)[0]) if len(a) > 2 else math.nan
            results.append({
                'scenario': name, 'seed': seed, 'point': label,
                'node': None if est is None else est.slope * DEG_PER_KN,
                'node_std': None if est is None else est.slope_std * DEG_PER_KN,
                'confidence': None if est is None else est.confidence,
                'updates': 0 if est is None else est.updates,
                'local': float(np.mean(a[:, 3])) * DEG_PER_KN,
                'regression': b_reg * DEG_PER_KN, 'samples': len(a)})
        if int(round(smp.t * 50)) % 25 == 0 and smp.x > 0.0:
            view = smp.plant
            try:
                samples.append((smp.x, view.draft, view.steady_need(), view.draft_slope()))
            except SteadyStateError:
                pass   # beyond the traction limit at this instant: no steady need

    duration = (points[-1][2] + 5.0) / (0.8 * sc.track_speed)
    run(sc, duration, seed, driver, on_sample=on_sample)
    return results


def steering_steps(actuator, seed: int, seconds: float = 30.0, noise: float = 5e-4):
    """A calibration manoeuvre on the plant's valve: random command steps (every 0.5-2 s,
    within +-0.1) on a slow sine, 50 Hz, the angle sensor with ``noise`` [rad or 1]."""
    rng = np.random.default_rng(seed)
    valve = actuator.start(0.0, 0.002)
    n = int(seconds * 50)
    t = np.arange(n) * 0.02
    command, measured = np.zeros(n), np.zeros(n)
    level, change = 0.0, 0
    for k in range(n):
        if k >= change:
            level, change = rng.uniform(-0.1, 0.1), k + int(rng.integers(25, 100))
        command[k] = level + 0.05 * math.sin(0.7 * t[k])
        measured[k] = valve.position + noise * rng.standard_normal()
        for _ in range(10):
            valve.step(command[k])
    return t, command, measured


def actuator_run(name: str, seed: int, seconds: float = 60.0) -> list[dict]:
    """The actuator fit on steering steps and on a closed-loop pass (50 Hz)."""
    sc = get_scenario(name)
    driver = make_driver('feedforward', sc, ControllerSettings(observer_time_constant=0.1))
    rows: list[tuple[float, float, float]] = []
    kind = sc.kind

    def on_sample(smp) -> None:
        m = smp.measurement
        rows.append((smp.t, smp.command,
                     m.steering_angle if kind == 'wheeled' else m.track_speed_ratio))

    run(sc, seconds, seed, driver, on_sample=on_sample)
    a = np.array(rows)
    act = sc.vehicle.actuator
    plant = {'dead_time': act.dead_time, 'time_constant': act.time_constant,
             'rate_limit': act.max_rate, 'dead_band': act.dead_band,
             'hysteresis': act.hysteresis}
    out = []
    for data, how in ((steering_steps(act, seed), 'steps'),
                      ((a[:, 0], a[:, 1], a[:, 2]), 'closed loop')):
        fit = fit_actuator(*data)
        out.append({'scenario': name, 'seed': seed, 'data': how, **fit.as_parameters(),
                    'rms': fit.rms, 'plant': plant})
    return out


def _error(node, truth) -> str:
    if node is None or not math.isfinite(truth) or truth == 0.0:
        return '   -  '
    return f'{100.0 * (node - truth) / abs(truth):+6.0f}%'


def main() -> None:
    """Print the tables (or JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seeds', type=int, nargs='+', default=[1])
    ap.add_argument('--scenarios', nargs='+', default=list(SCENARIOS))
    ap.add_argument('--actuator', action='store_true', help='also fit the actuator')
    ap.add_argument('--json', action='store_true')
    args = ap.parse_args()
    t0 = time.process_time()
    rows = [r for name in args.scenarios for seed in args.seeds for r in slope_run(name, seed)]
    acts = [f for name in ('field_wheeled_furrow', 'field_crawler_offset_plow')
            for f in actuator_run(name, args.seeds[0])] if args.actuator else []
    cpu = time.process_time() - t0
    if args.json:
        print(json.dumps({'slopes': rows, 'actuator': acts, 'cpu_s': cpu}, indent=1))
        return
    print(f'{"scenario":26s} {"seed":>4s} {"point":>13s} {"node":>8s} {"+-":>7s} {"w":>5s} '
          f'{"local":>8s} {"err":>7s} {"regr.":>8s} {"err":>7s}   [deg/kN]')
    for r in rows:
        node = '    -   ' if r['node'] is None else f'{r["node"]:8.4f}'
        std = '   -   ' if r['node_std'] is None else f'{r["node_std"]:7.4f}'
        w = '  -  ' if r['confidence'] is None else f'{r["confidence"]:5.2f}'
        print(f'{r["scenario"]:26s} {r["seed"]:4d} {r["point"]:>13s} {node} {std} {w} '
              f'{r["local"]:8.4f} {_error(r["node"], r["local"])} {r["regression"]:8.4f} '
              f'{_error(r["node"], r["regression"])}')
    for a in acts:
        print(f'actuator {a["scenario"]} ({a["data"]}): dead time '
              f'{a["actuator.dead_time"]:.3f} s, lag {a["actuator.time_constant"]:.3f} s, '
              f'rate {a["actuator.rate_limit"]:.3f} /s '
              f'(rms {a["rms"]:.2e}); plant {a["plant"]}')
    print(f'cpu {cpu:.1f} s')


if __name__ == '__main__':
    main()
