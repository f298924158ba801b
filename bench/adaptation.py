"""Curvature prediction error on the shipped bags, with and without online adaptation.

Each shipped bag is replayed twice through the node's processing (its preset, as shipped; the
second time with ``adaptation.enabled: false``) and the predicted curvature of every valid
cycle is compared with the bag's ``/truth/state`` curvature.

Usage: ``.venv/bin/python bench/adaptation.py [--json]``.
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from plow_slip_ros.pipeline.config import preset_for_bag
from plow_slip_ros.formats.params_file import preset_path
from plow_slip_ros.pipeline.config import load_node_config
from plow_slip_ros.tools.replay import replay

BAGS = Path(__file__).resolve().parent.parent / 'bags'


def run(bag: Path, adaptation: bool) -> dict:
    """One replay; returns its summary dict."""
    preset = preset_for_bag(bag)
    params, settings = load_node_config(preset_path(preset),
                                        {'adaptation.enabled': adaptation})
    with tempfile.TemporaryDirectory() as tmp:
        s = replay(bag, Path(tmp) / 'out', params, settings)
    return {'preset': preset, **s.as_dict()}


def main() -> None:
    """Print the table (or JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--json', action='store_true')
    args = ap.parse_args()
    rows = []
    for bag in sorted(p for p in BAGS.iterdir() if (p / 'metadata.yaml').is_file()):
        on, off = run(bag, True), run(bag, False)
        rows.append({'bag': bag.name, 'preset': on['preset'],
                     'truth_curvature_rms': on['truth_curvature_rms'],
                     'error_with_adaptation': on['curvature_rms_error'],
                     'error_without_adaptation': off['curvature_rms_error'],
                     'error_1s_with_adaptation': on['curvature_rms_error_1s'],
                     'error_1s_without_adaptation': off['curvature_rms_error_1s']})
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"{'bag':22s} {'preset':8s} {'true kappa RMS':>15s} {'error adapted':>14s} "
          f"{'error fixed':>12s} {'1 s: adapted':>13s} {'1 s: fixed':>11s}  [1/m]")
    for r in rows:
        print(f"{r['bag']:22s} {r['preset']:8s} {r['truth_curvature_rms']:15.5f} "
              f"{r['error_with_adaptation']:14.5f} {r['error_without_adaptation']:12.5f} "
              f"{r['error_1s_with_adaptation']:13.5f} {r['error_1s_without_adaptation']:11.5f}")


if __name__ == '__main__':
    main()
