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

#: top-level module -> rosdep key. Keys that the rosdistro lacks are defined in
#: rosdep/plow_slip_ros.yaml; every key is checked against a pinned copy of the rosdistro.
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
    'tf2_msgs': 'tf2_msgs',           # /tf, /tf_static of the replay's output bag
    'rosgraph_msgs': 'rosgraph_msgs',
    'lifecycle_msgs': 'lifecycle_msgs',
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


ROSDISTRO = ROOT / 'test' / 'data' / 'rosdistro'   # pinned by scripts/pin_rosdistro.py
PLATFORM = ('ubuntu', 'noble')                     # ROS 2 Jazzy's Ubuntu
INSTALLERS = ('apt', 'pip')


def pinned_rosdistro():
    """(packages released into Jazzy, {key: rule} of rosdep/base.yaml + python.yaml)."""
    import yaml
    lines = (ROSDISTRO / 'jazzy_packages.txt').read_text(encoding='utf-8').splitlines()
    packages = {line for line in lines if line and not line.startswith('#')}
    rules = {}
    for name in ('base.yaml', 'python.yaml'):
        rules.update(yaml.safe_load((ROSDISTRO / name).read_text(encoding='utf-8')) or {})
    return packages, rules


def custom_rules():
    """{key: rule} of the package's own rosdep file."""
    import yaml
    return yaml.safe_load((ROOT / 'rosdep' / 'plow_slip_ros.yaml').read_text(encoding='utf-8'))


def resolve(rule, platform=PLATFORM):
    """(installer, packages) of a rosdep rule on ``platform``, or None (rosdep's rule forms).

    A rule maps an OS to a package list, to ``{installer: {packages: [...]}}``, or to
    ``{codename or '*': either of those}``; an empty or null entry installs nothing.
    """
    os_name, codename = platform
    entry = (rule or {}).get(os_name)
    if isinstance(entry, dict) and not set(entry) & {*INSTALLERS, 'packages'}:
        entry = entry.get(codename, entry.get('*'))
    if isinstance(entry, str):
        entry = entry.split()
    if isinstance(entry, list):
        return ('apt', entry) if entry else None
    if isinstance(entry, dict):
        for installer in INSTALLERS:
            if isinstance(entry.get(installer), dict) and entry[installer].get('packages'):
                return installer, list(entry[installer]['packages'])
        if entry.get('packages'):
            return 'apt', list(entry['packages'])
    return None


def unresolved(keys, packages, rules, custom, platform=PLATFORM):
    """The keys of ``keys`` that rosdep could not install on ``platform``, with the reason."""
    bad = {}
    for key in sorted(keys):
        if key in packages:
            continue
        rule = rules.get(key, custom.get(key))
        if rule is None:
            bad[key] = 'Cannot locate rosdep definition'
        elif resolve(rule, platform) is None:
            bad[key] = f'no rule for {"/".join(platform)}'
    return bad


def test_every_rosdep_key_resolves_against_the_pinned_rosdistro():
    """Each key: a package released into Jazzy, a rule of the rosdistro or one of ours."""
    exec_keys, test_keys = declared()
    packages, rules = pinned_rosdistro()
    bad = unresolved(exec_keys | test_keys, packages, rules, custom_rules())
    assert not bad, ('rosdep would fail (add the key to rosdep/plow_slip_ros.yaml, or re-pin '
                     f'with scripts/pin_rosdistro.py if the rosdistro has it): {bad}')


def test_own_rosdep_keys_are_used_and_shadow_no_rosdistro_key():
    exec_keys, test_keys = declared()
    packages, rules = pinned_rosdistro()
    custom = custom_rules()
    assert set(custom) <= exec_keys | test_keys, 'rosdep/plow_slip_ros.yaml defines unused keys'
    assert not set(custom) & (set(rules) | packages), 'a custom key shadows a rosdistro key'


def test_own_pip_keys_install_what_setup_py_requires():
    """Every pip package of rosdep/plow_slip_ros.yaml on Ubuntu is a requirement of setup.py."""
    tree = ast.parse((ROOT / 'setup.py').read_text(encoding='utf-8'))
    required = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'install_requires':
            required = {re.match(r'[A-Za-z0-9_.-]+', ast.literal_eval(e)).group(0).lower()
                        for e in node.value.elts}
    extras = {'distributed'}     # dask[distributed]
    for key, rule in custom_rules().items():
        installer, names = resolve(rule)
        if installer == 'pip':
            assert {n.lower() for n in names} <= required | extras, (key, names)


def test_the_rosdep_check_fails_on_what_rosdep_refuses():
    packages, rules = pinned_rosdistro()
    # the keys of the issue: not in the rosdistro, so only our file makes them resolve
    assert unresolved({'python3-zstandard', 'python3-lz4'}, packages, rules, {}) == {
        'python3-zstandard': 'Cannot locate rosdep definition',
        'python3-lz4': 'Cannot locate rosdep definition'}
    assert unresolved({'rclpy', 'launch_ros', 'python3-numpy'}, packages, rules, {}) == {}
    assert unresolved({'x'}, set(), {'x': {'fedora': ['x']}}, {}) == {
        'x': 'no rule for ubuntu/noble'}
    assert resolve({'ubuntu': {'noble': None, '*': ['a']}}) is None
    assert resolve({'ubuntu': {'*': {'pip': {'packages': ['b']}}}}) == ('pip', ['b'])
    assert resolve({'ubuntu': {'pip': {'packages': ['mcap']}}}) == ('pip', ['mcap'])


def test_the_pinned_rosdistro_names_its_commit():
    source = (ROSDISTRO / 'SOURCE').read_text(encoding='utf-8').split()
    assert source[0] == 'ros/rosdistro' and re.fullmatch(r'[0-9a-f]{40}', source[1])
    for name in ('base.yaml', 'python.yaml', 'jazzy_packages.txt'):
        assert source[1] in (ROSDISTRO / name).read_text(encoding='utf-8').splitlines()[0]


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


#: third_party/ folder -> the upstream tree its files are an unmodified subset of
VENDORED = {'launch': 'ros2/launch', 'launch_ros': 'ros2/launch_ros',
            'composition_interfaces': 'ros2/rcl_interfaces'}


def test_vendored_code_keeps_its_licence_and_copyright_headers():
    """Ament_copyright's rule on the vendored code: a LICENSE per tree, a header per file.

    An Apache-2.0 LICENSE per upstream tree and the copyright and licence header in every
    source file (upstream's setup.py files excepted: upstream has them without).
    """
    third = ROOT / 'third_party'
    assert sorted(p.name for p in third.iterdir() if p.is_dir()) == sorted(VENDORED)
    assert (third / 'COLCON_IGNORE').is_file(), 'colcon must not build the vendored packages'
    readme = (third / 'README.md').read_text(encoding='utf-8')
    bad = []
    for folder, upstream in VENDORED.items():
        assert upstream in readme and re.search(rf'`{folder}/` \| {upstream} \| jazzy, '
                                                r'[0-9a-f]{40}', readme), folder
        assert 'Apache License' in (third / folder / 'LICENSE').read_text(encoding='utf-8')
        for path in sorted((third / folder).rglob('*.py')):
            head = path.read_text(encoding='utf-8')[:2000]
            if path.name != 'setup.py' and not (
                    re.search(r'Copyright \d{4}', head)
                    and 'Licensed under the Apache License, Version 2.0' in head):
                bad.append(str(path.relative_to(ROOT)))
    assert not bad, f'vendored files without their copyright header: {bad}'


def test_the_installed_package_does_not_ship_the_vendored_code():
    """setup.py's find_packages descends only into packages: third_party/ must not be one."""
    assert not (ROOT / 'third_party' / '__init__.py').exists()
    assert "'third_party'" not in (ROOT / 'setup.py').read_text(encoding='utf-8')
