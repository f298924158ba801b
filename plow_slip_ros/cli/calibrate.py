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
"""``plow-slip calibrate``: the command layer over :mod:`plow_slip_ros.tools.calibrate`."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from plow_slip_ros.cli.common import EXIT_OK, Command, user_path
from plow_slip_ros.errors import InputError


def _segment_rows(inputs: list[str], workers: int | None) -> list[dict]:
    """Segment rows of batch tables, else of bags replayed now.

    A table is a segments.parquet or a batch OUTDIR; bags are replayed by a batch into a
    temporary folder.
    """
    from plow_slip_ros.tools.batch import SEGMENTS_FILE, read_table, run_batch
    tables, bags = [], []
    for item in inputs:
        p = Path(item)
        if p.is_file() and p.suffix == '.parquet':
            tables.append(p)
        elif p.is_dir() and (p / SEGMENTS_FILE).is_file():
            tables.append(p / SEGMENTS_FILE)
        else:
            bags.append(item)
    rows: list[dict] = []
    for t in tables:
        with user_path('TABLE', t):
            try:
                rows.extend(read_table(t))
            except OSError:
                raise
            except Exception as err:  # noqa: BLE001 - pyarrow's errors on a bad file
                raise InputError(f'{t}: not a segment table ({type(err).__name__})') from err
    if bags:
        import tempfile
        with tempfile.TemporaryDirectory(prefix='plow-slip-calibrate-') as tmp:
            report = run_batch(bags, tmp, workers=workers, write_bags=False)
            bad = [r for r in report.rows if r['status'] != 'ok']
            if bad:     # not a calibration of a silent subset
                raise InputError(f'{len(bad)} of {report.bags} bags did not replay (first: '
                                 f"{bad[0]['bag']}: {bad[0]['error']})")
            rows.extend(read_table(Path(tmp) / SEGMENTS_FILE))
    return rows


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Fit the furrow side's soil difference from a season of bags; write a parameter file."""
    from plow_slip_ros.formats.files import dumps
    from plow_slip_ros.formats.params_file import preset_path
    from plow_slip_ros.pipeline.config import load_params
    from plow_slip_ros.tools import calibrate as cal
    rows = _segment_rows(args.inputs, args.workers)
    if args.field is not None:
        rows = [r for r in rows if args.field in str(r['bag'])]
        if not rows:
            raise InputError(f'--field {args.field}: no bag path contains it')
    config = args.config
    if config is None:
        kinds = {r['kind'] for r in rows if r.get('kind')}
        if len(kinds) != 1:
            raise InputError(f'the bags are of {len(kinds)} tractor kinds '
                             f'({", ".join(sorted(kinds)) or "none readable"}): calibrate one '
                             'tractor at a time or give --config')
        config = kinds.pop()
    path = preset_path(config)
    params = load_params(path)
    kept = cal.rows_of_kind(rows, params.tractor.kind)     # --config wheeled: wheeled only
    if len(kept) < len(rows):
        print(f'note: {len(rows) - len(kept)} segments of other tractor kinds left out '
              f'({config} is {params.tractor.kind})', file=sys.stderr)
    result = cal.fit(params, cal.segments_from_rows(kept), force=args.force)
    for problem in result.problems:
        print(f'plow-slip: warning: {problem} (written anyway: --force)', file=sys.stderr)
    with user_path('-o', args.output):
        cal.write_params_file(path, result, args.output)
    if args.json:
        print(dumps(result.as_dict()))
    else:
        print(f'{result.bags} bags, {result.segments} segments: soil.{result.furrow_side} - '
              f'soil.{result.land_side}: d_mu = {result.d_mu:+.4f} +- {result.d_mu_std:.4f} '
              f'(preset {result.preset_d_mu:+.4f}), d_f = {result.d_f:+.4f} +- '
              f'{result.d_f_std:.4f} (preset {result.preset_d_f:+.4f}) -> {args.output}')
        if result.change is not None:
            c = result.change
            print(f'soil change along the field at x = {c.x:.1f} m: d_f {c.before:+.4f} -> '
                  f'{c.after:+.4f}')
    return EXIT_OK


def _calibrate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('inputs', nargs='+', metavar='TABLE_OR_BAGS',
                   help="a batch's segments.parquet or OUTDIR, or bags / folders of bags "
                        '(replayed now)')
    p.add_argument('-o', '--output', required=True, metavar='PARAMS.yaml',
                   help='parameter file to write (the preset with the fitted soil)')
    p.add_argument('--field', metavar='NAME', help='only the bags whose path contains NAME')
    p.add_argument('--config', metavar='F', help="preset or parameter file to start from "
                   "(default: the bags' tractor kind)")
    p.add_argument('--workers', type=int, metavar='N', help='workers when bags are replayed')
    p.add_argument('--json', action='store_true', help='print the fit as JSON')
    p.add_argument('--force', action='store_true',
                   help='write the fit even when it is refused (chi2/dof beyond 10, a '
                        'parameter at its bound); the file then says why in a comment')


CALIBRATE = Command(
    'calibrate', "fit the furrow side's soil difference from a season of bags",
    _calibrate_arguments, cmd_calibrate,
    description='Fit the friction and rolling-resistance difference of the furrow side '
                '(soil.<furrow_side> - soil.<land side>) that best explains the measured '
                'curvature and drift of many bags of one field, with its uncertainty; write '
                'the preset with the fitted values as a parameter file.')
