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
"""Copyright headers, as ament_copyright checks them: every .py of the package has one.

The header is a comment block at the top of the file (after a ``#!`` line, if any):
``Copyright YYYY[-YYYY] HOLDER`` and then the Apache License 2.0 boilerplate notice exactly
as the appendix of LICENSE gives it (the license of package.xml and setup.py). Checked on
the Python package ``plow_slip_ros/``, ``setup.py`` and this file; ``third_party/`` keeps
its own headers (test_packaging.py), ``launch/`` and the rest of ``test/`` are not covered.
"""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
COPYRIGHT = re.compile(r'Copyright (\d{4})(-\d{4})? (\S.*)')


def boilerplate() -> list[str]:
    """The notice lines after ``Copyright [yyyy] [name of copyright owner]`` in LICENSE."""
    text = (ROOT / 'LICENSE').read_text(encoding='utf-8').splitlines()
    start = next(i for i, line in enumerate(text) if 'Copyright [yyyy]' in line)
    lines = [line[3:] if line.startswith('   ') else line.strip() for line in text[start + 1:]]
    while lines and not lines[-1]:
        lines.pop()
    return lines


def header_problem(path: Path) -> str:
    """'' if ``path`` starts with the copyright header, else what is wrong."""
    lines = path.read_text(encoding='utf-8').splitlines()
    if lines and lines[0].startswith('#!'):
        lines = lines[1:]
    block = []
    for line in lines:
        if not line.startswith('#'):
            break
        block.append(line[2:] if line.startswith('# ') else line[1:])
    if not block or not COPYRIGHT.fullmatch(block[0]):
        return 'no "# Copyright YYYY HOLDER" first line'
    if block[1:] != boilerplate():
        return 'the license notice differs from LICENSE\'s Apache-2.0 boilerplate'
    return ''


def package_files() -> list[Path]:
    """The files the check covers."""
    return sorted([*(ROOT / 'plow_slip_ros').rglob('*.py'), ROOT / 'setup.py',
                   Path(__file__).resolve()])


def test_license_is_apache_2():
    assert 'Apache License' in (ROOT / 'LICENSE').read_text(encoding='utf-8')[:200]
    assert '<license>Apache-2.0</license>' in (ROOT / 'package.xml').read_text(
        encoding='utf-8')
    notice = boilerplate()
    assert notice[0] == '' and notice[1].startswith('Licensed under the Apache License, V')
    assert notice[-1] == 'limitations under the License.'


def test_every_python_file_has_the_header():
    files = package_files()
    assert len(files) > 90
    bad = {str(p.relative_to(ROOT)): why for p in files if (why := header_problem(p))}
    assert not bad, bad


def test_the_check_finds_a_missing_or_altered_header(tmp_path):
    good = (ROOT / 'setup.py').read_text(encoding='utf-8')
    cases = {
        'none.py': '"""No header."""\n',
        'no_year.py': good.replace('Copyright 2026', 'Copyright'),
        'altered.py': good.replace('"AS IS" BASIS', 'AS IS BASIS'),
        'late.py': '"""Docstring first."""\n' + good,
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text, encoding='utf-8')
        assert header_problem(tmp_path / name), name
    (tmp_path / 'script.py').write_text('#!/usr/bin/env python3\n' + good, encoding='utf-8')
    assert header_problem(tmp_path / 'script.py') == ''
