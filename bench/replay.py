"""Offline replay speed against the bare cost of reading and decoding the bag.

On the longest shipped bag (``bags/manifest.json``: longest duration, then most messages, then
the largest ``.mcap``), in one run, each pass repeated ``--repeat`` times (median reported):

* bare pass: open the bag with rosbags' rosbag2 reader and decode every message with the
  ROS 2 Jazzy typestore's ``deserialize_cdr``: the floor of any tool that looks at every
  message;
* replay: :func:`plow_slip_ros.tools.replay.replay` with the bag's default preset into a temporary
  folder (reading, processing, writing the output bag), with the compiled kernels (after
  :func:`plow_slip_ros.model.warm_up`) and, with ``--reference``, with the numpy reference
  kernels (``PLOW_SLIP_KERNELS=reference``).

Reported: wall and process CPU time of each pass (the machine may be shared: CPU times leave
out the waits for a core), the replay speed as a multiple of real time (bag duration / replay
time), target >= 100x, and replay / bare, target <= 2x, on both wall and CPU times; the load
average. ``--sizes`` also replays once per output
compression (zstd, the default; lz4; none), with and without the inputs
(``--outputs-only``), and reports each output's size against the input bag's (target with the
inputs: <= 1.5x) and its replay wall time.

``--split`` samples the replays' stacks every 0.5 ms of process CPU time (``ITIMER_PROF``,
so the waits for a core on a shared machine are left out) and reports the share of each part:
reading (the MCAP scanner and reader, decompression), decoding (the input CDR into samples,
the truth), the cycle (the processor's input checks, filters and estimator glue), the model's
solves and path (``model/``, the compiled kernels included), encoding (the outputs' CDR),
writing (the output bag, compression) and the rest (the driving loop, set-up).

Usage: ``.venv/bin/python bench/replay.py [--bag NAME] [--repeat 3] [--reference] [--sizes]
[--split] [--json]``.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# measure this checkout's package, not whichever one the environment installed (an editable
# install of another worktree would otherwise be imported: the script's folder is bench/)
sys.path.insert(0, str(ROOT))
TARGET_REAL_TIME = 100.0   # [1] replay at least this many times faster than real time
TARGET_RATIO = 2.0         # [1] replay at most this many times the bare pass


def longest_bag() -> dict:
    """The manifest entry of the longest shipped bag."""
    manifest = json.loads((ROOT / 'bags' / 'manifest.json').read_text(encoding='utf-8'))
    return max(manifest['bags'], key=lambda b: (
        b['duration'], b['message_count'], sum(f['bytes'] for f in b['files'].values())))


#: The parts of a replay, by the innermost frame of a sample that lies in one of these files
#: (path fragments; the first matching part wins, from the innermost frame outwards).
SPLIT_PARTS = (
    ('reading', ('formats/bag/scanner.py', 'formats/bag/reader.py', 'formats/bag/records.py')),
    ('writing', ('formats/bag/writer.py',)),
    ('encoding', ('formats/codec.py', 'pipeline/outputs.py', 'pipeline/visualization.py',
                  'pipeline/sinks.py:encoded', 'replay.py:cycle', 'replay.py:diagnostics',
                  'formats/cdr.py:encode', 'formats/cdr.py:CdrWriter')),
    ('decoding', ('pipeline/decoders.py', 'replay.py:sample', 'replay.py:message',
                  'formats/cdr.py')),
    ('model', ('plow_slip_ros/model/',)),
    ('cycle', ('plow_slip_ros/pipeline/',)),
)
#: Frames that count for their caller's part: the private helpers of the CDR module, shared
#: by its decoders and its encoders (``_header``, ``_stamp``, ``_append_strings``, ...).
SPLIT_HELPERS = ('formats/cdr.py:_',)


def split(bag: Path, kind: str, repeat: int, interval: float = 5e-4) -> dict[str, float]:
    """Share of each :data:`SPLIT_PARTS` part (and ``rest``) of ``repeat`` replays' CPU time.

    A statistical profile: the stack is sampled every ``interval`` seconds of process CPU
    time (SIGPROF). Time spent in compiled code shows on the Python frame that called it.
    """
    import collections
    import signal
    counts: collections.Counter[str] = collections.Counter()

    def where(frame) -> str:
        while frame is not None:
            code = frame.f_code
            name = f'{code.co_filename}:{code.co_qualname}'
            if any(f in name for f in SPLIT_HELPERS):
                frame = frame.f_back
                continue
            for part, fragments in SPLIT_PARTS:
                if any(f in name for f in fragments):
                    return part
            frame = frame.f_back
        return 'rest'

    def handler(_sig, frame) -> None:
        counts[where(frame)] += 1

    replay_pass(bag, kind)
    previous = signal.signal(signal.SIGPROF, handler)
    signal.setitimer(signal.ITIMER_PROF, interval, interval)
    try:
        for _ in range(repeat):
            replay_pass(bag, kind)
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0.0, 0.0)
        signal.signal(signal.SIGPROF, previous)
    total = sum(counts.values()) or 1
    return {part: counts[part] / total for part in [p for p, _ in SPLIT_PARTS] + ['rest']}


def bare_pass(bag: Path) -> tuple[float, float, int]:
    """Read and deserialise every message: (wall time [s], CPU time [s], messages)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    cpu = time.process_time()
    start = time.perf_counter()
    store = get_typestore(Stores.ROS2_JAZZY)
    count = 0
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            store.deserialize_cdr(raw, conn.msgtype)
            count += 1
    return time.perf_counter() - start, time.process_time() - cpu, count


def replay_pass(bag: Path, kind: str, kernels: str = 'compiled',
                **options) -> tuple[float, dict, int, float]:
    """Replay into a temporary folder with the preset of ``kind`` and the ``kernels``.

    Returns (wall time [s], summary, output size [B], CPU time [s]); ``options`` go to the
    replay (``compression``, ``outputs_only``).
    """
    from plow_slip_ros.formats.params_file import preset_path
    from plow_slip_ros.model.backend import KERNELS_VARIABLE
    from plow_slip_ros.pipeline.config import load_node_config
    from plow_slip_ros.tools.replay import replay
    params, settings = load_node_config(preset_path(kind))
    before = os.environ.get(KERNELS_VARIABLE)
    os.environ[KERNELS_VARIABLE] = kernels
    try:
        with tempfile.TemporaryDirectory() as tmp:
            cpu = time.process_time()
            start = time.perf_counter()
            summary = replay(bag, Path(tmp) / 'out', params, settings, progress=False,
                             **options)
            wall = time.perf_counter() - start
            cpu = time.process_time() - cpu
            size = sum(f.stat().st_size for f in (Path(tmp) / 'out').iterdir())
    finally:
        if before is None:
            os.environ.pop(KERNELS_VARIABLE, None)
        else:
            os.environ[KERNELS_VARIABLE] = before
    return wall, summary.as_dict(), size, cpu


def sizes(bag: Path, kind: str) -> list[dict]:
    """Output size and wall time of one replay per compression, with and without inputs."""
    bag_bytes = sum(f.stat().st_size for f in bag.iterdir())
    rows = []
    for outputs_only in (False, True):
        for compression in ('zstd', 'lz4', 'none'):
            wall, _, size, _ = replay_pass(bag, kind, compression=compression,
                                           outputs_only=outputs_only)
            rows.append({'compression': compression, 'inputs': not outputs_only,
                         'bytes': size, 'over_input': size / bag_bytes, 'wall_s': wall,
                         'input_bytes': bag_bytes})
    return rows


def bag_kind(bag: Path) -> str:
    """The tractor kind the simulator wrote into metadata.yaml (wheeled by default)."""
    import yaml
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text(encoding='utf-8'))
    custom = meta['rosbag2_bagfile_information'].get('custom_data') or {}
    return 'tracked' if custom.get('plow_slip_ros.sim.kind') == 'tracked' else 'wheeled'


def run(name: str | None, repeat: int, with_sizes: bool = False,
        with_reference: bool = False, with_split: bool = False) -> dict:
    """Both passes ``repeat`` times on one bag; medians and the two ratios."""
    from plow_slip_ros.model import warm_up
    warm = warm_up()
    load_before = os.getloadavg()[0]
    manifest = json.loads((ROOT / 'bags' / 'manifest.json').read_text(encoding='utf-8'))
    entry = longest_bag() if name is None else next(
        b for b in manifest['bags'] if b['name'] == name)
    bag = ROOT / entry['path']
    kind = bag_kind(bag)
    bare, replays, summary, messages = [], [], {}, 0
    bare_cpu, replay_cpu, numpy_wall, numpy_cpu = [], [], [], []
    for _ in range(repeat):            # interleaved: drifts of the machine hit both alike
        wall, cpu, messages = bare_pass(bag)
        bare.append(wall)
        bare_cpu.append(cpu)
        wall, summary, _, cpu = replay_pass(bag, kind)
        replays.append(wall)
        replay_cpu.append(cpu)
        if with_reference:
            wall, _, _, cpu = replay_pass(bag, kind, 'reference')
            numpy_wall.append(wall)
            numpy_cpu.append(cpu)
    bare_s, replay_s = statistics.median(bare), statistics.median(replays)
    bare_c, replay_c = statistics.median(bare_cpu), statistics.median(replay_cpu)
    duration = entry['duration']
    real_time = duration / replay_s
    ratio = replay_s / bare_s
    med = statistics.median
    return {
        'warm_up_s': warm,
        'load_average_before_after': f'{load_before:.1f}/{os.getloadavg()[0]:.1f}',
        'bare_cpu_s': bare_cpu, 'replay_cpu_s': replay_cpu,
        'bare_cpu_median_s': bare_c, 'replay_cpu_median_s': replay_c,
        'replay_cpu_real_time_factor': duration / replay_c,
        'replay_cpu_over_bare_cpu': replay_c / bare_c,
        'reference_kernels_replay_median_s': med(numpy_wall) if numpy_wall else None,
        'reference_kernels_replay_cpu_median_s': med(numpy_cpu) if numpy_cpu else None,
        'bag': entry['path'],
        'preset': kind,
        'duration_s': duration,
        'messages': messages,
        'cycles': summary['cycles'],
        'repeat': repeat,
        'bare_s': bare,
        'replay_s': replays,
        'bare_median_s': bare_s,
        'replay_median_s': replay_s,
        'bare_real_time_factor': duration / bare_s,
        'replay_real_time_factor': real_time,
        'replay_over_bare': ratio,
        'target_real_time_factor': TARGET_REAL_TIME,
        'target_replay_over_bare': TARGET_RATIO,
        'meets_real_time_target': real_time >= TARGET_REAL_TIME,
        'meets_ratio_target': ratio <= TARGET_RATIO,
        'python': sys.version.split()[0],
        'sizes': sizes(bag, kind) if with_sizes else None,
        'split': split(bag, kind, repeat) if with_split else None,
        'load_average_end': f'{os.getloadavg()[0]:.1f}',
    }


def main() -> None:
    """Command line."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--bag', help='shipped bag name (default: the longest in the manifest)')
    ap.add_argument('--repeat', type=int, default=3, help='runs of each pass [3]')
    ap.add_argument('--reference', action='store_true',
                    help='also replay with the numpy reference kernels')
    ap.add_argument('--sizes', action='store_true',
                    help='also the output size per compression, with and without inputs')
    ap.add_argument('--split', action='store_true',
                    help="also the share of each part of the replay's CPU time (sampled)")
    ap.add_argument('--json', action='store_true', help='print the figures as JSON')
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error('--repeat must be at least 1')
    r = run(args.bag, args.repeat, args.sizes, args.reference, args.split)
    if args.json:
        print(json.dumps(r, indent=2))
        return

    def verdict(ok: bool) -> str:
        return 'met' if ok else 'MISSED'

    print(f"bag        {r['bag']} ({r['preset']}, {r['duration_s']:.0f} s, "
          f"{r['messages']} messages, {r['cycles']} cycles), median of {r['repeat']}")
    print(f"bare pass  {r['bare_median_s']:.3f} s  ({r['bare_real_time_factor']:.0f}x real "
          'time): rosbags read + deserialize_cdr of every message')
    print(f"replay     {r['replay_median_s']:.3f} s  ({r['replay_real_time_factor']:.1f}x real "
          f"time; target >= {TARGET_REAL_TIME:.0f}x: "
          f"{verdict(r['meets_real_time_target'])})")
    print(f"ratio      replay / bare = {r['replay_over_bare']:.2f}  (target <= "
          f"{TARGET_RATIO:.0f}x: {verdict(r['meets_ratio_target'])})")
    print(f"CPU        bare {r['bare_cpu_median_s']:.3f} s, "
          f"replay {r['replay_cpu_median_s']:.3f} s"
          f" ({r['replay_cpu_real_time_factor']:.1f}x real time, "
          f"{r['replay_cpu_over_bare_cpu']:.2f}x the bare pass); load "
          f"{r['load_average_before_after']}, warm-up {r['warm_up_s']:.2f} s")
    if r['reference_kernels_replay_median_s'] is not None:
        print(f"reference  kernels: replay {r['reference_kernels_replay_median_s']:.3f} s wall, "
              f"{r['reference_kernels_replay_cpu_median_s']:.3f} s CPU")
    if r['split'] is not None:
        print('split      ' + ', '.join(f'{part} {100 * share:.0f} %'
                                        for part, share in r['split'].items())
              + f" of the replay's CPU time (sampled; load {r['load_average_end']} at the end)")
    for row in r['sizes'] or ():
        print(f"output     {row['compression']:4s} {'with' if row['inputs'] else 'without':7s} "
              f"inputs: {row['bytes'] / 1e6:6.2f} MB = {row['over_input']:.2f}x the input "
              f"({row['input_bytes'] / 1e6:.2f} MB), replay {row['wall_s']:.3f} s")


if __name__ == '__main__':
    main()
