"""Build the shipped bags: one 60 s bag per scenario, manifest.json and README.md.

Run from the repository root: ``.venv/bin/python bags/build.py``. A bag that exists already is
kept (the simulator never overwrites); delete ``bags/<name>/`` to rebuild it. The manifest and
the README are rewritten from the bags and the scenario descriptions every time.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import re
import sys
from importlib.metadata import version
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from plow_slip_ros.cli.main import main as plow_slip  # noqa: E402
from plow_slip_ros.formats.bag import BagReader  # noqa: E402
from plow_slip_ros.sim import SCENARIOS, TOPICS, TRUTH_LABELS, TruthState  # noqa: E402

BAGS = ROOT / 'bags'
# The shipped bags were made on the numpy plant step; kept there, a rebuilt bag is byte for byte
# the shipped one (the compiled step, `plow-slip simulate`'s default, agrees to ~1e-13).
os.environ.setdefault('PLOW_SLIP_SIM_KERNELS', 'reference')
DURATION = 60.0  # [s]
#: Seed per scenario (1 unless a scenario needs another one).
SEEDS: dict[str, int] = {}
PRESETS = {'tracked': 'config/tracked.yaml', 'wheeled': 'config/wheeled.yaml'}
GENERATOR_PACKAGES = ('rosbags', 'mcap', 'numpy', 'scipy', 'zstandard')


def command(name: str, seed: int) -> str:
    """The command line that writes the bag of one scenario."""
    return (f'plow-slip simulate --scenario {name} --duration {DURATION:g} --seed {seed} '
            f'-o bags/{name}')


def build_bag(name: str, seed: int) -> None:
    """Write ``bags/<name>`` unless it exists."""
    if (BAGS / name).exists():
        return
    argv = command(name, seed).split()[1:]
    argv[-1] = str(BAGS / name)
    if plow_slip(argv) != 0:
        raise SystemExit(f'failed: {command(name, seed)}')


def _file_entry(path: Path) -> dict[str, object]:
    return {'bytes': path.stat().st_size,
            'sha256': hashlib.sha256(path.read_bytes()).hexdigest()}


def manifest_entry(name: str, seed: int) -> dict[str, object]:
    """The manifest entry of one bag."""
    folder = BAGS / name
    reader = BagReader(folder)
    return {
        'name': name, 'path': f'bags/{name}', 'scenario': name, 'duration': DURATION,
        'seed': seed, 'compress': True, 'command': command(name, seed),
        'message_count': reader.info.message_count,
        'topics': dict(sorted(reader.info.topics.items())),
        'files': {f'{name}.mcap': _file_entry(folder / f'{name}.mcap'),
                  'metadata.yaml': _file_entry(folder / 'metadata.yaml')},
    }


def readme(entries: list[dict]) -> str:
    """The text of bags/README.md."""
    attrs = dict(re.findall(r'^\s{8}(\w+): (.+?)$', TruthState.__doc__ or '', re.M))
    out = [f'''# Shipped bags

Simulated field runs of a plowing tractor, one {DURATION:g} s bag per scenario, written by the
plant simulator (`plow_slip_ros/sim`, independent of the node's slip model) through
`bags/build.py`. Each bag is a rosbag2 folder (`metadata.yaml` + `<name>.mcap`, MCAP storage,
zstd-compressed chunks, ROS 2 Jazzy message types, offered QoS reliable / volatile / keep last
10), readable by `ros2 bag`, Foxglove, `rosbags` and `plow_slip_ros.formats.bag.BagReader`.
`manifest.json` lists every bag with its scenario, duration, seed, compression flag, message
count and the sha256 of both files; `test/test_bags_shipped.py` regenerates each bag and
checks that the bytes are identical.

Stamps start at 2023-11-14 22:13:20 UTC (`1700000000 s`, a fixed epoch so that the bytes are
reproducible); the log time of every message equals its `header.stamp`.

Replay one through the node's processing with `plow-slip replay bags/<name> -o OUT --report
r.png`, or play it to a live node with `plow-slip play bags/<name> --clock` (like
`ros2 bag play`). The bytes depend on the library versions recorded in
`manifest.json` (`generator`); `metadata.yaml` holds no wall time (only the simulated start
time and duration, the counts, the QoS and the `custom_data`: scenario, kind, seed, duration,
truth labels).

## Scenarios
''']
    for e in entries:
        sc = SCENARIOS[e['scenario']]
        size = e['files'][f"{e['name']}.mcap"]['bytes']
        out.append(f"### `{e['name']}`\n\n{' '.join(sc.description.split())}\n\n"
                   f"{e['duration']:g} s, seed {e['seed']}, {e['message_count']} messages, "
                   f"{size / 1e6:.2f} MB. Regenerate with:\n\n```sh\n{e['command']}\n```\n\n"
                   f"Node preset: `{PRESETS[sc.kind]}` (its `wrench_sensor.x/.y` are the "
                   f"simulated hitch sensor's, x = {sc.hitch.x:g} m, y = {sc.hitch.y:g} m).\n")
    out.append('## Topics\n\n| topic | type | rate | frame |\n|---|---|---|---|')
    for t in TOPICS:
        if t.msgtype == 'nav_msgs/msg/Odometry':
            frame = '`odom` → `base_link` (child)'
            frame += ', noise-free' if t.name.startswith('/truth') else ''
        elif t.frame_id:
            frame = f'`{t.frame_id}`'
        else:
            frame = '(no header)' if 'MultiArray' in t.msgtype else '(empty)'
        out.append(f'| `{t.name}` | `{t.msgtype}` | {t.rate:g} Hz | {frame} |')
    out.append('''
`/joint_states` carries `name = ['front_steering_joint']` with the front wheel angle [rad, +
left] on the wheeled tractor, `name = ['track_speed_ratio']` with the belt speed ratio ε on the
crawler. The node subscribes to `hitch/wrench`, `odom`, `imu/data` and `joint_states`; the
`/truth/*` topics are the labels.

## Truth labels

`/truth/state` (`std_msgs/msg/Float64MultiArray`, 50 Hz) holds the noise-free state in this
order; `layout.dim[0].label` (and `custom_data` `plow_slip_ros.sim.truth_labels` in
`metadata.yaml`) is the comma-separated list of the names.

| # | label | meaning |
|---|---|---|''')
    out.extend(f'| {i} | `{n}` | {attrs.get(n, "")} |' for i, n in enumerate(TRUTH_LABELS))
    out.append('''
## Playing a bag

With a ROS 2 Jazzy install: `ros2 bag play bags/<name> --clock` and the node with
`-p use_sim_time:=true`. Without ros2cli (the PyPI wheels), the package's player does the same:

```sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
.venv/bin/slip_node --ros-args --params-file config/wheeled.yaml -p use_sim_time:=true &
plow-slip play bags/wheeled_furrow --clock     # or: .venv/bin/python -m plow_slip_ros.cli play
```

`play` options: `--rate R` (speed factor; 0 = as fast as possible), `--clock` (publish
`/clock` with the log time), `--topics T ...`, `--loop`, `--wait-for-subscribers S` (wait for
a subscriber on every played topic first). Ctrl-C stops it (exit 0).

Foxglove: open `bags/<name>/<name>.mcap` (Open local file). A Plot panel takes
`/truth/state.data[0]` (true curvature), `/hitch/wrench.wrench.force.x` or
`/odom.twist.twist.linear.x`; a 3D panel shows `/odom` and `/truth/odom` in frame `odom`. For
the node's outputs live, play the bag and connect Foxglove through `foxglove_bridge` (a ROS
install).
''')
    return '\n'.join(out)


def main() -> int:
    """Build missing bags, then rewrite manifest.json and README.md."""
    names = list(SCENARIOS)
    for name in names:
        build_bag(name, SEEDS.get(name, 1))
    entries = [manifest_entry(n, SEEDS.get(n, 1)) for n in names]
    doc = {
        'description': 'Shipped simulated bags (see bags/README.md); regenerate each with its '
                       'command; test/test_bags_shipped.py checks the sha256 of both files.',
        'generator': {'python': platform.python_version(),
                      **{p: version(p) for p in GENERATOR_PACKAGES}},
        'bags': entries,
    }
    (BAGS / 'manifest.json').write_text(json.dumps(doc, indent=2) + '\n', encoding='utf-8')
    (BAGS / 'README.md').write_text(readme(entries), encoding='utf-8')
    total = sum(p.stat().st_size for p in BAGS.rglob('*') if p.is_file())
    print(f'{len(entries)} bags, {total / 1e6:.1f} MB in bags/')
    return 0


if __name__ == '__main__':
    sys.exit(main())
