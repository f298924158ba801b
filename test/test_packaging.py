"""package.xml declares exactly what the code imports; the shipped files are installed.

Every top-level import of ``plow_slip_ros/``, ``launch/`` and ``test/`` (ast), plus the ROS
message packages named by type strings (``'nav_msgs/msg/Path'``: the node and the player
import them by name), is mapped to its rosdep key by :data:`ROSDEP_KEYS`; stdlib modules are
excluded with ``sys.stdlib_module_names``. An import missing from the table fails, an
import whose key package.xml lacks fails, and a declared key that nothing imports fails.
"""
import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = 'plow_slip_ros'
#: where the installed code lives (exec_depend) and where only the tests do (test_depend)
EXEC_SOURCES = ('plow_slip_ros', 'launch')
TEST_SOURCES = ('test',)

#: top-level module -> rosdep key. Keys ending in -pip that rosdistro lacks are defined in
#: rosdep/plow_slip_ros.yaml (python3-rosbags-pip and python3-hypothesis are rosdistro's).
ROSDEP_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'numba': 'python3-numba',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'mcap': 'python3-mcap-pip',
    'rosbags': 'python3-rosbags-pip',
    'zstandard': 'python3-zstandard',
    'lz4': 'python3-lz4',
    'dask': 'python3-dask-pip',
    'distributed': 'python3-distributed-pip',
    'pyarrow': 'python3-pyarrow-pip',
    'hypothesis': 'python3-hypothesis',
    'pytest': 'python3-pytest',
    'rclpy': 'rclpy',
    'rcl_interfaces': 'rcl_interfaces',
    'builtin_interfaces': 'builtin_interfaces',
    'ament_index_python': 'ament_index_python',
    'ament_flake8': 'ament_flake8',
    'ament_pep257': 'ament_pep257',
    'launch': 'launch',
    'launch_ros': 'launch_ros',
    'std_msgs': 'std_msgs',
    'geometry_msgs': 'geometry_msgs',
    'nav_msgs': 'nav_msgs',
    'sensor_msgs': 'sensor_msgs',
    'diagnostic_msgs': 'diagnostic_msgs',
    'visualization_msgs': 'visualization_msgs',
    'rosgraph_msgs': 'rosgraph_msgs',
}
#: declared keys that no Python import uses, with the reason
NOT_IMPORTED = {
    'ros2launch': 'the `ros2 launch` command for launch/plow_slip.launch.py',
    # declared ahead of the Dask/Parquet code of issue 10, developed in parallel: drop these
    # three entries once plow_slip_ros imports dask, distributed and pyarrow
    'python3-dask-pip': 'Dask (in flight)',
    'python3-distributed-pip': 'Dask distributed (in flight)',
    'python3-pyarrow-pip': 'Parquet via pyarrow (in flight)',
}
#: module imported only when present, with the fallback when absent (no key needed)
OPTIONAL = {}

MESSAGE_TYPE = re.compile(r'^([a-z][a-z0-9_]*)/(msg|srv|action)/[A-Z][A-Za-z0-9]*$')


def local_modules():
    """Top-level names that are this repository's own modules."""
    return {PACKAGE} | {p.stem for p in (ROOT / 'test').glob('*.py')}


def scan(source, filename='<source>', message_types=True):
    """{top-level module: first line} of the imports (and message type strings) of ``source``.

    Message type strings count in the package (it imports those types by name), not in the
    tests, which name absent packages on purpose.
    """
    found = {}
    for node in ast.walk(ast.parse(source, filename=filename)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif message_types and isinstance(node, ast.Constant) and isinstance(node.value, str) \
                and MESSAGE_TYPE.match(node.value):
            names = [MESSAGE_TYPE.match(node.value).group(1)]
        else:
            continue
        for name in names:
            found.setdefault(name.split('.')[0], node.lineno)
    return found


def imports_of(folder):
    """{top-level module: first 'file:line'} of the imports and message types in ``folder``."""
    found = {}
    for path in sorted((ROOT / folder).rglob('*.py')):
        source = path.read_text(encoding='utf-8')
        for top, line in scan(source, str(path), folder in EXEC_SOURCES).items():
            found.setdefault(top, f'{path.relative_to(ROOT)}:{line}')
    return found


def third_party(folders):
    """The non-stdlib, non-local imports of ``folders``: {module: where}."""
    local = local_modules()
    found = {}
    for folder in folders:
        for mod, where in imports_of(folder).items():
            if mod not in sys.stdlib_module_names and mod not in local and mod != '__future__':
                found.setdefault(mod, where)
    return found


def declared():
    """(exec_depend keys, test_depend keys) of package.xml."""
    root = ET.parse(ROOT / 'package.xml').getroot()
    deps = {tag: {e.text.strip() for e in root.iter(tag)}
            for tag in ('depend', 'exec_depend', 'test_depend')}
    return deps['depend'] | deps['exec_depend'], deps['depend'] | deps['test_depend']


def test_every_import_has_a_rosdep_key_in_the_table():
    found = third_party(EXEC_SOURCES + TEST_SOURCES)
    unknown = {m: w for m, w in found.items() if m not in ROSDEP_KEYS and m not in OPTIONAL}
    assert not unknown, ('imports without a rosdep key in ROSDEP_KEYS (add the key to the '
                         f'table and to package.xml): {unknown}')


def test_package_xml_declares_every_import():
    exec_keys, test_keys = declared()
    missing = [f'<exec_depend>{ROSDEP_KEYS[m]}</exec_depend> (import {m} at {w})'
               for m, w in third_party(EXEC_SOURCES).items()
               if m in ROSDEP_KEYS and ROSDEP_KEYS[m] not in exec_keys]
    missing += [f'<test_depend>{ROSDEP_KEYS[m]}</test_depend> (import {m} at {w})'
                for m, w in third_party(TEST_SOURCES).items()
                if m in ROSDEP_KEYS and ROSDEP_KEYS[m] not in exec_keys | test_keys]
    assert not missing, 'package.xml lacks:\n' + '\n'.join(missing)


def test_package_xml_declares_nothing_unused():
    exec_keys, test_keys = declared()
    used = {ROSDEP_KEYS[m] for m in third_party(EXEC_SOURCES + TEST_SOURCES)
            if m in ROSDEP_KEYS} | set(NOT_IMPORTED)
    unused = sorted((exec_keys | test_keys) - used)
    assert not unused, f'declared in package.xml but imported nowhere: {unused}'


def test_exec_dependencies_are_not_only_test_dependencies():
    exec_keys, test_keys = declared()
    needed = {ROSDEP_KEYS[m] for m in third_party(EXEC_SOURCES) if m in ROSDEP_KEYS}
    assert not (needed & (test_keys - exec_keys)), 'imported by the package, declared as test'


def test_custom_rosdep_keys_are_defined():
    import yaml
    defined = set(yaml.safe_load((ROOT / 'rosdep' / 'plow_slip_ros.yaml').read_text()))
    upstream = {'python3-rosbags-pip'}          # rosdistro's rosdep/python.yaml has them
    custom = {k for k in ROSDEP_KEYS.values() if k.endswith('-pip')} - upstream
    assert custom == defined


def test_the_scan_sees_imports_and_message_types():
    found = scan("import numpy.linalg\nfrom rosbags.typesys import Stores\nimport json\n"
                 "from . import sibling\nT = 'visualization_msgs/msg/MarkerArray'\n"
                 "U = 'not/a/type'\n")
    assert {n for n in found if n not in sys.stdlib_module_names} == {
        'numpy', 'rosbags', 'visualization_msgs'}
    assert 'visualization_msgs' not in scan("T = 'visualization_msgs/msg/Marker'\n",
                                            message_types=False)
    assert {'rclpy', 'nav_msgs'} <= set(third_party(('plow_slip_ros',)))


def test_setup_installs_the_shipped_files():
    tree = ast.parse((ROOT / 'setup.py').read_text(encoding='utf-8'))
    text = ast.unparse(tree)
    for needed in ("'share/' + PACKAGE + '/config'", "glob('config/*.yaml')",
                   "'share/' + PACKAGE + '/launch'", "'docs/model.md'",
                   "'docs/foxglove_layout.json'", "['package.xml']",
                   "['resource/' + PACKAGE]"):
        assert needed in text, needed
    for rel in ('LICENSE', 'docs/model.md', 'docs/foxglove_layout.json', 'resource/' + PACKAGE,
                'launch/plow_slip.launch.py'):
        assert (ROOT / rel).is_file(), rel


def test_metadata_agrees_between_package_xml_and_setup_py():
    root = ET.parse(ROOT / 'package.xml').getroot()
    text = (ROOT / 'setup.py').read_text(encoding='utf-8')
    assert f"version='{root.findtext('version')}'" in text
    assert f"license='{root.findtext('license')}'" in text
    maintainer = root.find('maintainer')
    assert f"maintainer_email='{maintainer.get('email')}'" in text
    assert 'Apache License' in (ROOT / 'LICENSE').read_text(encoding='utf-8')
    assert root.findtext('license') == 'Apache-2.0'
    assert not maintainer.get('email').endswith('.invalid')


def model_doc_sections():
    """Numbers of the '## N.' sections of docs/model.md."""
    text = (ROOT / 'docs' / 'model.md').read_text(encoding='utf-8')
    return {int(m) for m in re.findall(r'^## (\d+)\. ', text, flags=re.M)}, text


def test_references_into_docs_model_md_exist():
    sections, _ = model_doc_sections()
    bad = []
    for path in sorted((ROOT / PACKAGE).rglob('*.py')):
        for lineno, line in enumerate(path.read_text(encoding='utf-8').splitlines(), 1):
            for ref in re.findall(r'docs/model\.md §§?(\d+)', line):
                if int(ref) not in sections:
                    bad.append(f'{path.relative_to(ROOT)}:{lineno} §{ref}')
    assert not bad, f'references to missing sections of docs/model.md: {bad}'


def test_nothing_cites_the_unshipped_model_file():
    bad = []
    for path in sorted((ROOT / PACKAGE).rglob('*.py')):
        for lineno, line in enumerate(path.read_text(encoding='utf-8').splitlines(), 1):
            if re.search(r'(?<!docs/)MODEL\.md', line):
                bad.append(f'{path.relative_to(ROOT)}:{lineno}')
    assert not bad, f'MODEL.md is not in the repository; cite docs/model.md: {bad}'


def test_docs_model_md_lists_every_model_parameter():
    from plow_slip_ros.model.params import PARAMETER_SPECS
    _, text = model_doc_sections()
    missing = [name for name in PARAMETER_SPECS
               if f'`{name}`' not in text
               and f"`{re.sub(r'^soil[.](left|right)[.]', 'soil.<side>.', name)}`" not in text]
    assert not missing, f'parameters missing from docs/model.md §12: {missing}'
    sections, _ = model_doc_sections()
    assert sections == set(range(1, 13))


def layout_leaves(node):
    """Panel ids at the leaves of a Foxglove layout tree."""
    if isinstance(node, str):
        return [node]
    return layout_leaves(node['first']) + layout_leaves(node['second'])


def test_foxglove_layout_shows_the_replay_outputs():
    import json
    from plow_slip_ros.pipeline.outputs import DIAGNOSTICS_TOPIC, OUTPUTS
    from plow_slip_ros.pipeline.records import SLIP_FIELDS
    layout = json.loads((ROOT / 'docs' / 'foxglove_layout.json').read_text(encoding='utf-8'))
    panels = layout['configById']
    assert sorted(layout_leaves(layout['layout'])) == sorted(panels)
    kinds = {pid.split('!')[0] for pid in panels}
    assert kinds == {'3D', 'Plot', 'DiagnosticSummary', 'DiagnosticStatusPanel'}
    topics = {o.topic: o for o in OUTPUTS.values()}
    shown = {}
    for pid, config in panels.items():
        if pid.startswith('3D!'):
            assert config['followTf'] in ('odom', 'base_link')
            shown.update({t: config['followTf'] for t, c in config['topics'].items()
                          if c.get('visible')})
        elif pid.startswith('Plot!'):
            for path in config['paths']:
                topic, field = re.match(r'^(/[\w/]+)\.(.+)$', path['value']).groups()
                assert topic in topics, topic
                index = re.fullmatch(r'data\[(\d+)\]', field)
                if topic.endswith('/slip_state'):
                    assert path['label'].split()[0] == SLIP_FIELDS[int(index.group(1))]
                else:
                    assert field == 'data' and topics[topic].msgtype == 'std_msgs/msg/Float64'
                shown[topic] = 'plot'
        else:
            assert config['topicToRender'] == DIAGNOSTICS_TOPIC
    assert shown['/plow_slip/predicted_path'] == 'odom'
    assert shown['/plow_slip/markers'] == 'base_link'
    assert {'/plow_slip/slip_state', '/plow_slip/curvature_correction'} <= set(shown)
