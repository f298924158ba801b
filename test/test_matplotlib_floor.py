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
"""The matplotlib floor of setup.py (3.6.3, Ubuntu 24.04's python3-matplotlib) holds.

The venv has a newer matplotlib, so this checks the code instead: the plotting modules use
no API added after 3.6 (from the matplotlib release notes of 3.7 to 3.10), and setup.py
states the floor the README names. The plots themselves were run once on 3.6.3 (commit
7026184: test_cli's plots, the replay report, paper-figures in a 3.6.3 venv built from
source); this keeps later edits from raising the floor silently.
"""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PLOTTING = [ROOT / 'plow_slip_ros' / 'tools' / 'plots.py',
            ROOT / 'plow_slip_ros' / 'tools' / 'evaluation_plot.py',
            ROOT / 'bench' / 'feedforward_anatomy.py']
#: API -> the matplotlib version that added it.
NEWER = {
    r'\.ecdf\(': '3.8', r"loc=['\"]outside": '3.7', r'per_subplot_kw': '3.7',
    r'remove_inner_ticks': '3.8', r'labelfontfamily': '3.8', r'\.grouped_bar\(': '3.11',
    r'get_figure\(root=': '3.10', r'Colorizer': '3.10', r'InsetIndicator': '3.10',
    r'subplot_mosaic\([^)]*width_ratios': '3.7', r'set_layout_engine\([\'"]compressed': '3.7',
}


def test_setup_py_floor_is_ubuntu_2404s():
    text = (ROOT / 'setup.py').read_text(encoding='utf-8')
    assert re.search(r"'matplotlib>=3\.6\.3'", text)
    assert 'matplotlib (>= 3.6.3' in (ROOT / 'README.md').read_text(encoding='utf-8')


def test_plots_use_no_api_newer_than_3_6():
    used = {}
    for path in PLOTTING:
        text = path.read_text(encoding='utf-8')
        for pattern, version in NEWER.items():
            if re.search(pattern, text):
                used[f'{path.name}: {pattern}'] = version
    assert not used, used


def test_the_check_sees_a_newer_api(tmp_path):
    sample = "ax.ecdf(x)\nfig.legend(loc='outside upper center')\n"
    hits = [p for p in NEWER if re.search(p, sample)]
    assert len(hits) == 2
