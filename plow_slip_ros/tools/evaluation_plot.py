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
"""The evaluation's figure: does the feed-forward help, and by how much?

Grouped bars per scenario and controller (mean and sd over the scored seeds) of the summary
:func:`plow_slip_ros.tools.evaluate.evaluate_runs` returns, with the feed-forward's ratio to
the best peer written over its bars.
"""
from __future__ import annotations

import math
import os
from typing import Any, Mapping

import numpy as np

from plow_slip_ros.tools.evaluate import NO_ADAPTATION, ORACLE, PEERS, Evaluation


_STYLE = {'tracker': '0.6', 'integral': 'tab:orange', 'yaw_observer': 'tab:green',
          'sideslip_observer': 'tab:purple', 'feedforward': 'tab:blue',
          'feedforward_draft_only': 'tab:cyan', NO_ADAPTATION: 'tab:gray', ORACLE: 'tab:red'}
_LABELS = {'tracker': 'pure pursuit alone', 'integral': 'AgOpenGPS integral (peer)',
           'yaw_observer': 'yaw-rate observer (peer)',
           'sideslip_observer': 'sideslip observer (peer)',
           'feedforward': 'feed-forward, hitch dynamometer',
           'feedforward_draft_only': 'feed-forward, draft pins',
           NO_ADAPTATION: 'feed-forward, no adaptation',
           ORACLE: 'oracle: yaw observer + true steady need (the limit)'}
#: The panels of the figure: (title, side, metric, its sd or None).
_PANELS = (('RMS lateral error at the plow', 'plow', 'rms_mean', 'rms_std'),
           ('RMS lateral error at C (what every controller steers)', 'c', 'rms_mean',
            'rms_std'),
           ('95th percentile |error| at the plow (seeds pooled)', 'plow', 'p95', None),
           ("peak |error| at the plow in the 10 m after the scenario's event", 'plow',
            'event', 'event_std'))


def _event_of(entry: Mapping[str, Any]) -> str:
    """The scenario's own event (soil change, draft step), else the plow-in."""
    for name in ('soil_change', 'draft_step'):
        if name in entry.get('events', {}):
            return name
    return 'plow_in'


def _value(m: Mapping[str, Any], side: str, key: str | None, event: str) -> float:
    if key is None:
        return math.nan
    if key.startswith('event'):
        key = f'peak_{event}' + key[len('event'):]
    value = m[side].get(key)
    return math.nan if value is None else float(value)


def evaluation_figure(summary: Mapping[str, Any]):
    """Does the feed-forward help, and by how much? Grouped bars per scenario.

    Four panels (:data:`_PANELS`): RMS at the plow and at C, p95 at the plow, the peak at
    the plow after the scenario's event; per scenario one bar per controller, its mean over
    the scored seeds with ±1 sd over the seeds as the error bar (none for the pooled p95).
    Above the feed-forward's bar: its ratio to the best peer on that metric (below 1: the
    feed-forward is better). Lower is better everywhere.
    """
    from plow_slip_ros.tools import plots
    plt = plots.plt
    scs = summary['scenarios']
    controllers = list(scs[0]['controllers']) if scs else []
    peers = [p for p in summary.get('peers', PEERS) if p in controllers]
    fig, axes = plt.subplots(2, 2, figsize=(max(15.0, 2.6 * len(scs)), 9.5))
    width = 0.8 / max(len(controllers), 1)
    x = np.arange(len(scs))
    for ax, (title, side, key, sd) in zip(axes.flat, _PANELS):
        for j, name in enumerate(controllers):
            means = [100 * _value(e['controllers'][name], side, key, _event_of(e)) for e in scs]
            sds = [100 * _value(e['controllers'][name], side, sd, _event_of(e)) for e in scs]
            pos = x - 0.4 + width * (j + 0.5)
            ax.bar(pos, means, width * 0.92, color=_STYLE.get(name, 'k'),
                   label=_LABELS.get(name, name),
                   yerr=None if sd is None else sds, capsize=2,
                   error_kw={'elinewidth': 0.8, 'ecolor': 'k'})
            if name == 'feedforward' and peers:
                for i, e in enumerate(scs):
                    best = min(_value(e['controllers'][p], side, key, _event_of(e))
                               for p in peers)
                    mine = means[i] / 100.0
                    if math.isfinite(mine) and best > 0:
                        top = mine + (sds[i] / 100.0 if sd is not None and
                                      math.isfinite(sds[i]) else 0.0)
                        ax.annotate(f'x{mine / best:.2f}', (pos[i], 100 * top),
                                    xytext=(0, 3), textcoords='offset points',
                                    ha='center', va='bottom', fontsize=7,
                                    color='tab:blue', fontweight='bold')
        ax.set_xticks(x)
        ax.set_xticklabels([f"{e['name']}\n({e['length']:g} m pass, "
                            f"{_event_of(e).replace('_', ' ')} at "
                            f"{e['events'].get(_event_of(e), 0.0):g} m)" for e in scs],
                           fontsize=8)
        ax.set_ylabel('lateral error [cm]')
        ax.set_title(title, fontsize=10)
        ax.grid(True, axis='y', lw=0.3)
        ax.set_xlabel('scenario')
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=9, loc='upper center', ncol=min(len(labels), 4),
               bbox_to_anchor=(0.5, 0.955), frameon=False)
    seeds = summary.get('seeds', [])
    fig.suptitle('Does the feed-forward help? Lateral errors per scenario and controller, '
                 f'mean +- 1 sd over {len(seeds)} seed(s); lower is better; '
                 'x1.05 = feed-forward / best peer', fontsize=12, y=0.995)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.93))
    return fig


def plot(evaluation: Evaluation, path: str | os.PathLike[str]) -> None:
    """PNG of :func:`evaluation_figure` of the evaluation's summary."""
    from plow_slip_ros.tools import plots
    plots.save(evaluation_figure(evaluation.summary), path)
