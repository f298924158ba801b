"""Pin the parts of the rosdistro that package.xml's rosdep keys need, as test data.

    python scripts/pin_rosdistro.py ROSDISTRO_CHECKOUT [COMMIT]

Reads ``rosdep/base.yaml``, ``rosdep/python.yaml`` and ``jazzy/distribution.yaml`` of a
checkout of ros/rosdistro (at ``COMMIT``, default HEAD, read with ``git show``) and writes
into test/data/rosdistro/:

- ``base.yaml``, ``python.yaml``: the rules of the keys package.xml declares that these files
  define, verbatim (trimmed: the whole files are ~0.5 MB);
- ``jazzy_packages.txt``: every package released into Jazzy (the rosdep keys of ROS packages);
- ``SOURCE``: the commit they were taken from.

test/test_packaging.py checks package.xml against them; a key that none of them defines
(nor rosdep/plow_slip_ros.yaml) fails there, so re-run this script after adding a key.
"""
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ET

import yaml

ROOT = pathlib.Path(__file__).resolve().parent.parent
OUT = ROOT / 'test' / 'data' / 'rosdistro'


def declared_keys() -> set[str]:
    """Every dependency key of package.xml."""
    root = ET.parse(ROOT / 'package.xml').getroot()
    return {e.text.strip() for tag in ('depend', 'exec_depend', 'build_depend', 'test_depend',
                                       'buildtool_depend') for e in root.iter(tag)}


def show(checkout: str, commit: str, path: str) -> str:
    """The text of ``path`` at ``commit`` in the rosdistro checkout."""
    return subprocess.run(['git', '-C', checkout, 'show', f'{commit}:{path}'], check=True,
                          capture_output=True, text=True).stdout


def main(argv: list[str]) -> int:
    """Write the pinned files; returns the exit code."""
    if len(argv) not in (2, 3):
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    checkout = argv[1]
    commit = subprocess.run(['git', '-C', checkout, 'rev-parse', argv[2] if len(argv) == 3
                             else 'HEAD'], check=True, capture_output=True,
                            text=True).stdout.strip()
    keys = declared_keys()
    OUT.mkdir(parents=True, exist_ok=True)
    header = (f'# Trimmed from ros/rosdistro {{path}} at {commit}:\n'
              '# the rules of the keys that package.xml declares (scripts/pin_rosdistro.py).\n')
    for name in ('base', 'python'):
        path = f'rosdep/{name}.yaml'
        rules = yaml.safe_load(show(checkout, commit, path))
        kept = {k: rules[k] for k in sorted(keys & set(rules))}
        text = yaml.safe_dump(kept, default_flow_style=None, sort_keys=True) if kept else '{}\n'
        (OUT / f'{name}.yaml').write_text(header.format(path=path) + text)
    distribution = yaml.safe_load(show(checkout, commit, 'jazzy/distribution.yaml'))
    released = sorted({pkg for repo in distribution['repositories'].values()
                       for pkg in (repo.get('release') or {}).get('packages', [])}
                      | {name for name, repo in distribution['repositories'].items()
                         if repo.get('release') and 'packages' not in repo['release']})
    (OUT / 'jazzy_packages.txt').write_text(
        f'# Packages released into ROS 2 Jazzy: ros/rosdistro jazzy/distribution.yaml at '
        f'{commit}\n' + '\n'.join(released) + '\n')
    (OUT / 'SOURCE').write_text(f'ros/rosdistro {commit}\n')
    print(f'pin_rosdistro: {len(released)} Jazzy packages, rules of '
          f'{len(keys) - len(keys & set(released))} non-ROS keys looked up, commit {commit}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
