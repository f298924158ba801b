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
"""The feed-forward's node settings, one at a time, on the TUNING seeds (never the scored ones).

    PYTHONPATH=. python bench/feedforward_variants.py [--kind wheeled|tracked]
        [--tau S] [--set NAME=VALUE ...] [--label TEXT]

runs the ``feedforward`` controller of the closed-loop evaluation on the kind's tuning
scenarios (:data:`~plow_slip_ros.tools.evaluate.TUNING_SCENARIOS`), tuning seeds 101-103,
300 m passes, with the residual observer τ ``--tau`` and the node settings ``--set`` over the
preset, and prints the mean RMS cross-track error at C: the tuning's objective, so a figure
here compares with the tuning's trials. It is how the presets' settings that the tuning does
not search (the measured steering's low-pass, the drift part's τψ, ...) were chosen.
"""
from __future__ import annotations

import argparse
import sys
import time


def main(argv: list[str]) -> int:
    """Run the variant, print its objective."""
    import numpy as np

    import plow_slip_ros.model as model
    from plow_slip_ros.sim import get_scenario
    from plow_slip_ros.tools.evaluate import (
        TUNING_SCENARIOS, ControllerSettings, run_controller)
    from plow_slip_ros.tools.tuning import TUNING_LENGTH, TUNING_SEEDS
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--kind', choices=('wheeled', 'tracked'), default='wheeled')
    p.add_argument('--tau', type=float, default=0.05, help='observer.time_constant [s]')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='a node setting over the preset (float, or true/false)')
    p.add_argument('--label', default='')
    args = p.parse_args(argv)
    overrides = {}
    for item in args.set:
        name, _, value = item.partition('=')
        if not name or not value:
            p.error(f'--set {item!r}: give NAME=VALUE')
        overrides[name] = {'true': True, 'false': False}.get(value.lower()) \
            if value.lower() in ('true', 'false') else float(value)
    scenarios = [n for n in TUNING_SCENARIOS if get_scenario(n).kind == args.kind]
    settings = ControllerSettings(observer_time_constant=args.tau, node_overrides=overrides)
    model.warm_up()
    start = time.process_time()
    rms = [run_controller(sc, 'feedforward', seed, settings, length=TUNING_LENGTH)['c']['rms']
           for sc in scenarios for seed in TUNING_SEEDS]
    print(f'{args.label or args.kind} tau {args.tau:g} s {overrides}: mean RMS at C '
          f'{100.0 * float(np.mean(rms)):.3f} cm over {len(rms)} passes '
          f'({time.process_time() - start:.0f} s CPU)')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
