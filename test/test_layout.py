"""The README's Layout names every module of the package, in layer order.

The Layout block of README.md lists the folders (indent 2, ``name/``) and their modules
(indent 4, ``name.py``; a subpackage at indent 4, ``name/``, with its modules at indent 6)
from the bottom up. The tests read the package tree: a module that is
not listed fails (so does a listed one that is gone), and so does a module that imports a
module of the package listed below it (the list is the reading order and the layer order).
"""
import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / 'plow_slip_ros'
ENTRY = re.compile(r'^( {2}| {4}| {6})(\S+?(?:\.py|/))(?:\s|$)')


def layout() -> list[str]:
    """The listed modules and folders in order: ``'model/'``, ``'model/params.py'``, ..."""
    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    section = text.split('\n## Layout\n', 1)[1].split('\n## ', 1)[0]
    block = section.split('```\n', 2)[1]
    assert block.startswith('plow_slip_ros/\n'), 'the Layout block starts at the package'
    out, folder, sub = [], '', ''
    for line in block.splitlines()[1:]:
        m = ENTRY.match(line)
        if m is None:
            continue
        indent, name = len(m.group(1)), m.group(2)
        if indent == 2:
            folder = name if name.endswith('/') else ''
            sub = ''
            out.append(name)
        elif indent == 4:
            assert folder, f'{name!r} is indented under no folder'
            sub = folder + name if name.endswith('/') else ''
            out.append(folder + name)
        else:
            assert sub, f'{name!r} is indented under no subfolder'
            out.append(sub + name)
    return out


def tree() -> set[str]:
    """Every module of the package (``__init__.py`` aside), relative to the package."""
    return {p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob('*.py')
            if p.name != '__init__.py'}


def test_layout_names_every_module():
    listed = layout()
    unlisted = sorted(tree() - set(listed))
    assert not unlisted, f'README Layout does not name {unlisted}'
    gone = sorted(n for n in listed if n.endswith('.py') and n not in tree())
    assert not gone, f'README Layout names modules that do not exist: {gone}'
    assert len(set(listed)) == len(listed), 'a module is listed twice'


def _imports(path: Path) -> set[str]:
    """The package modules (as layout names) and packages (``'model/'``) a module imports."""
    rel = path.relative_to(PACKAGE)
    here = 'plow_slip_ros.' + '.'.join(rel.with_suffix('').parts[:-1])
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Import):
            names = [(a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parts = here.split('.')[:len(here.split('.')) - node.level + 1]
                base = '.'.join(parts + ([base] if base else []))
            names = [(base, a.name) for a in node.names]
        else:
            continue
        for module, name in names:
            for candidate in (f'{module}.{name}' if name else None, module):
                if candidate is None or not candidate.startswith('plow_slip_ros.'):
                    continue
                parts = candidate.split('.')[1:]
                file = PACKAGE.joinpath(*parts).with_suffix('.py')
                if file.is_file():
                    found.add('/'.join(parts) + '.py')
                    break
                if PACKAGE.joinpath(*parts).is_dir():
                    found.add('/'.join(parts) + '/')
                    break
    return found


def test_layout_lists_each_module_above_the_modules_that_import_it():
    listed = layout()
    position = {name: i for i, name in enumerate(listed)}
    bad = []
    for name in listed:
        if not name.endswith('.py') or name not in tree():
            continue
        own_folder = name.rsplit('/', 1)[0] + '/' if '/' in name else ''
        for dep in _imports(PACKAGE / name):
            if dep == own_folder or dep == 'errors.py' or dep not in position:
                continue    # its own package's __init__; the exception base comes first
            if position[dep] > position[name]:
                bad.append(f'{name} imports {dep}, listed below it')
    assert not bad, '; '.join(bad)


def test_the_layout_parser_sees_folders_and_modules():
    listed = layout()
    assert listed[0] == 'errors.py'
    assert {'model/', 'sim/', 'formats/', 'pipeline/', 'ros/', 'tools/', 'cli/'} <= set(listed)
    assert listed.index('model/') < listed.index('pipeline/') < listed.index('tools/')
    assert 'pipeline/ports.py' in listed and 'cli/__main__.py' in listed
