"""The layout's rules, read from the source: no import cycle, layers, rclpy only under ros/.

model/ (the physics) imports, besides the standard library and the package's own model/ and
errors.py, only numpy, scipy and numba (its compiled kernels, model/compiled.py).

Every ``import`` and ``from ... import`` of the package (function-level ones included) is an
edge of the module graph. The tests fail on a cycle, on a layer importing one above it, on a
ROS import outside ``plow_slip_ros/ros/`` and on a private name used across modules.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / 'plow_slip_ros'
#: Top-level modules of ROS 2 (rclpy and the message packages); only ros/ may import them.
ROS_MODULES = {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'geometry_msgs',
               'nav_msgs', 'sensor_msgs', 'diagnostic_msgs', 'visualization_msgs',
               'launch', 'launch_ros', 'rosidl_runtime_py'}
# ament_index_python (a pure-Python look-up of an installed package's share folder, no rclpy)
# may serve formats/params_file.py, which finds the shipped presets in an install space.
#: The only third-party modules model/ may import (numba: the compiled kernels).
MODEL_THIRD_PARTY = {'numpy', 'scipy', 'numba'}
#: What each layer may import of the package (besides itself and errors.py).
ALLOWED = {
    'model': set(),
    'sim': set(),
    'formats': {'model'},
    'pipeline': {'model', 'formats'},
    'ros': {'model', 'pipeline', 'formats'},
    'tools': {'model', 'pipeline', 'formats', 'sim'},
    'cli': {'model', 'pipeline', 'formats', 'sim', 'tools', 'ros'},
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix('')
    parts = list(rel.parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def _imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(module, names imported from it, line) of every import in the file."""
    tree = ast.parse(path.read_text(encoding='utf-8'))
    package = _module_name(path)
    if path.name != '__init__.py':
        package = package.rsplit('.', 1)[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parent = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(parent + ([base] if base else []))
            out.append((base, [a.name for a in node.names], node.lineno))
    return out


def _package_modules() -> dict[str, Path]:
    return {_module_name(p): p for p in PACKAGE.rglob('*.py')}


def _resolve(target: str, names: list[str], modules: dict[str, Path]) -> list[str]:
    """The package modules an import statement loads (a submodule named in a from-import too)."""
    found = []
    for name in names:
        if f'{target}.{name}' in modules:
            found.append(f'{target}.{name}')
    if target in modules:
        found.append(target)
    return found


def _graph() -> dict[str, set[str]]:
    modules = _package_modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        for target, names, _ in _imports(path):
            for dep in _resolve(target, names, modules):
                if dep != mod:
                    graph[mod].add(dep)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    result = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                result.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return result


def _layer(module: str) -> str | None:
    parts = module.split('.')
    return parts[1] if len(parts) > 1 and parts[1] in ALLOWED else None


def test_the_cycle_detector_finds_a_cycle():
    assert _cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]
    assert _cycles({'a': {'b'}, 'b': set()}) == []


def test_no_import_cycle():
    cycles = _cycles(_graph())
    assert not cycles, 'import cycles: ' + '; '.join(' <-> '.join(c) for c in cycles)


def test_layers_import_only_the_layers_below():
    bad = []
    for mod, deps in _graph().items():
        layer = _layer(mod)
        if layer is None:
            continue
        for dep in deps:
            other = _layer(dep)
            if other is not None and other != layer and other not in ALLOWED[layer]:
                bad.append(f'{mod} imports {dep}')
    assert not bad, '\n'.join(bad)


@pytest.mark.parametrize('top', sorted(p.name for p in PACKAGE.iterdir() if p.is_dir()
                                       and (p / '__init__.py').exists()))
def test_ros_imports_only_under_ros(top):
    if top == 'ros':
        pytest.skip('ros/ is where they belong')
    bad = []
    for path in (PACKAGE / top).rglob('*.py'):
        for target, _, line in _imports(path):
            if target.split('.')[0] in ROS_MODULES:
                bad.append(f'{path.relative_to(ROOT)}:{line} imports {target}')
    assert not bad, '\n'.join(bad)


def _private_uses(path: Path, modules: dict[str, Path]) -> list[str]:
    tree = ast.parse(path.read_text(encoding='utf-8'))
    own = _module_name(path) if path.is_relative_to(PACKAGE) else None
    aliases: dict[str, str] = {}
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or '').startswith('plow_slip_ros'):
            for a in node.names:
                full = f'{node.module}.{a.name}'
                if full in modules:
                    aliases[a.asname or a.name] = full
                elif a.name.startswith('_') and not a.name.startswith('__') \
                        and node.module != own:
                    bad.append(f'{path.relative_to(ROOT)}:{node.lineno} imports '
                               f'{node.module}.{a.name}')
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith('plow_slip_ros') and a.asname:
                    aliases[a.asname] = a.name
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and \
                node.value.id in aliases and node.attr.startswith('_') and \
                not node.attr.startswith('__'):
            bad.append(f'{path.relative_to(ROOT)}:{node.lineno} uses '
                       f'{aliases[node.value.id]}.{node.attr}')
    return bad


def test_no_private_name_across_modules():
    modules = _package_modules()
    files = sorted(PACKAGE.rglob('*.py')) + sorted((ROOT / 'test').glob('*.py')) + \
        sorted((ROOT / 'bench').glob('*.py'))
    bad = [b for f in files for b in _private_uses(f, modules)]
    assert not bad, '\n'.join(bad)


def test_model_imports_only_numpy_scipy_and_numba():
    import sys
    bad = []
    for path in (PACKAGE / 'model').rglob('*.py'):
        for target, _, line in _imports(path):
            top = target.split('.')[0]
            if top and top not in sys.stdlib_module_names and top != 'plow_slip_ros' \
                    and top not in MODEL_THIRD_PARTY:
                bad.append(f'{path.relative_to(ROOT)}:{line} imports {target}')
    assert not bad, '\n'.join(bad)
