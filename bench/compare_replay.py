"""Compare every output of two replays of one bag: float deviations per topic, text mismatches.

A change of the solver's numerics changes the replay's bytes; this says by how much the
outputs moved. Both bags are read with rosbags (ROS 2 Jazzy typestore); the messages of each
output topic (``/plow_slip/...`` and ``/diagnostics``) are paired in log-time order and
flattened to their leaves: numbers are compared as floats (max absolute deviation, and max
relative deviation |a - b| / max(|a|, |b|) over the leaves with max(|a|, |b|) > ``--floor``),
strings must be equal or, when both parse as numbers (diagnostic values), are compared as
floats too.

Usage: ``.venv/bin/python bench/compare_replay.py BASELINE_BAG NEW_BAG [--json]``; the exit
status is 1 when a topic's message count or a non-numeric text differs.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any, Iterator

import numpy as np


def leaves(msg: Any, prefix: str = '') -> Iterator[tuple[str, Any]]:
    """(field path, value) of every leaf of a rosbags message."""
    if isinstance(msg, (bool, int, float, str)):
        yield prefix, msg
    elif isinstance(msg, np.ndarray):
        for i, v in enumerate(msg.ravel().tolist()):
            yield f'{prefix}[{i}]', v
    elif isinstance(msg, (list, tuple)):
        for i, v in enumerate(msg):
            yield from leaves(v, f'{prefix}[{i}]')
    else:
        for name in getattr(msg, '__dataclass_fields__', {}):
            if name != '__msgtype__':
                yield from leaves(getattr(msg, name), f'{prefix}.{name}')


def messages(bag: Path) -> dict[str, list[Any]]:
    """The deserialised messages of the output topics, per topic, in log-time order."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list[Any]] = defaultdict(list)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections
                 if c.topic.startswith('/plow_slip/') or c.topic == '/diagnostics']
        for conn, _, raw in reader.messages(connections=conns):
            out[conn.topic].append(store.deserialize_cdr(raw, conn.msgtype))
    return out


def _number(v: Any) -> float | None:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)):
        return float(v)
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def compare(base: Path, new: Path, floor: float = 1e-6) -> dict[str, Any]:
    """Per topic: messages, leaves, max |a - b|, max relative deviation, text mismatches."""
    a, b = messages(base), messages(new)
    report: dict[str, Any] = {}
    for topic in sorted(set(a) | set(b)):
        ma, mb = a.get(topic, []), b.get(topic, [])
        row = {'messages': [len(ma), len(mb)], 'leaves': 0, 'max_abs': 0.0, 'max_rel': 0.0,
               'worst_field': '', 'text_mismatches': 0, 'nan_mismatches': 0}
        for x, y in zip(ma, mb):
            for (path, u), (_, v) in zip(leaves(x), leaves(y)):
                row['leaves'] += 1
                if u == v:
                    continue
                fu, fv = _number(u), _number(v)
                if fu is None or fv is None:
                    row['text_mismatches'] += 1
                    continue
                if math.isnan(fu) or math.isnan(fv):
                    row['nan_mismatches'] += not (math.isnan(fu) and math.isnan(fv))
                    continue
                dev = abs(fu - fv)
                scale = max(abs(fu), abs(fv))
                if dev > row['max_abs']:
                    row['max_abs'], row['worst_field'] = dev, path
                if scale > floor:
                    row['max_rel'] = max(row['max_rel'], dev / scale)
        report[topic] = row
    return report


def main() -> None:
    """Command line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('baseline', type=Path)
    ap.add_argument('new', type=Path)
    ap.add_argument('--floor', type=float, default=1e-6,
                    help='values below this are left out of the relative deviation')
    ap.add_argument('--json', action='store_true')
    args = ap.parse_args()
    report = compare(args.baseline, args.new, args.floor)
    bad = any(r['messages'][0] != r['messages'][1] or r['text_mismatches'] or
              r['nan_mismatches'] for r in report.values())
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{'topic':44s} {'msgs':>6s} {'max abs':>10s} {'max rel':>10s} text  worst field")
        for topic, r in report.items():
            n = r['messages'][0] if r['messages'][0] == r['messages'][1] else r['messages']
            print(f"{topic:44s} {str(n):>6s} {r['max_abs']:10.2e} {r['max_rel']:10.2e} "
                  f"{r['text_mismatches']:4d}  {r['worst_field']}")
    sys.exit(1 if bad else 0)


if __name__ == '__main__':
    main()
