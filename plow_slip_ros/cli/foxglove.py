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
"""``plow-slip foxglove-layout``: a Foxglove layout for the node's topics under a namespace."""
from __future__ import annotations

import argparse
import sys

from plow_slip_ros.cli.common import EXIT_OK, Command, user_path


def cmd_foxglove_layout(args: argparse.Namespace) -> int:
    """Write the layout of :func:`plow_slip_ros.tools.foxglove.foxglove_layout`."""
    from plow_slip_ros.formats.files import dumps
    from plow_slip_ros.tools.foxglove import foxglove_layout, write_layout
    settings, kind = None, args.kind
    if args.config is not None:
        from plow_slip_ros.formats.params_file import preset_path
        from plow_slip_ros.pipeline.config import load_node_config
        params, settings = load_node_config(preset_path(args.config))
        kind = kind or params.tractor.kind
    layout = foxglove_layout(args.namespace, args.node_name, kind or 'wheeled', settings)
    if args.output == '-':
        sys.stdout.write(dumps(layout) + '\n')
        return EXIT_OK
    with user_path('-o', args.output):
        write_layout(args.output, layout)
    print(f'wrote {args.output}')
    return EXIT_OK


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--namespace', default='', metavar='NS',
                   help="the node's namespace, e.g. tractor1 or /fleet/tractor1 [none]")
    p.add_argument('--node-name', default='plow_slip', metavar='NAME',
                   help='the node name (-r __node:=NAME) [plow_slip]')
    p.add_argument('--kind', choices=('wheeled', 'tracked'), default=None,
                   help='which control correction to plot [the --config tractor, else wheeled]')
    p.add_argument('--config', metavar='F', default=None,
                   help="parameter file or preset whose frames.* and diagnostics.hardware_id "
                        'the panels use [the defaults]')
    p.add_argument('-o', '--output', default='-', metavar='FILE',
                   help='the layout JSON to write (Foxglove: Layouts, Import from file) '
                        '[- : stdout]')


FOXGLOVE_LAYOUT = Command(
    'foxglove-layout', "a Foxglove layout for the node's topics under a namespace", _arguments,
    cmd_foxglove_layout,
    description='A Foxglove layout (3D views of the predicted path in frames.odom and of the '
                'markers in frames.base_link, plots of the slip state and the corrections, '
                "diagnostics) naming the node's topics under --namespace, from the output "
                'table of pipeline/outputs.py.')
