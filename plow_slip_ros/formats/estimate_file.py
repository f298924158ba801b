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
"""The field file of the draft-sensitivity estimate: one per field, saved and loaded.

A sibling of the parameter file (:mod:`~plow_slip_ros.formats.params_file`): one YAML mapping
under the key ``plow_slip_draft_estimate``, SI units::

    plow_slip_draft_estimate:
      version: 1
      control: steering_angle      # or track_speed_ratio: what the numbers are of
      offset: 0.0071               # a [rad or 1]: the slow need at the centre draft
      slope: -1.8e-07              # b [rad/N or 1/N]
      covariance: [[1.0e-06, 2.0e-11], [2.0e-11, 4.0e-14]]   # of (a, b)
      centre: 11800.0              # D_c [N]
      prior_slope_std: 5.0e-06     # sigma_b0 (the confidence is 1 - sigma_b / sigma_b0)
      updates: 57

Loading checks every value (finite numbers, a symmetric positive semi-definite covariance,
the control of the tractor that loads it) and raises a one-line :class:`ConfigFileError`.
Writing goes through a temporary file and a rename (no partial file on an error).
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping

import yaml

from plow_slip_ros.errors import ConfigFileError
from plow_slip_ros.formats.params_file import load_yaml_file

KEY = 'plow_slip_draft_estimate'
VERSION = 1
CONTROLS = ('steering_angle', 'track_speed_ratio')
_NUMBERS = ('offset', 'slope', 'centre', 'prior_slope_std', 'updates')


def _number(path: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(float(value)):
        raise ConfigFileError(path, f'{name} must be a finite number, got {value!r:.40}')
    return float(value)


def estimate_fields(path: str | os.PathLike[str], control: str) -> dict[str, Any]:
    """The checked fields of a field file for a tractor whose control is ``control``.

    Returns:
        ``{'offset', 'slope', 'covariance' ((paa, pab), (pab, pbb)), 'centre',
        'prior_slope_std', 'updates' (int)}``.

    Raises:
        ConfigFileError: missing, not YAML, not a draft estimate, another version or
            control, a value missing, not finite or out of range, a covariance that is not
            symmetric positive semi-definite.
    """
    where = str(path)
    doc = load_yaml_file(path)
    if not isinstance(doc, Mapping) or not isinstance(doc.get(KEY), Mapping):
        raise ConfigFileError(where, f'not a draft estimate (no {KEY!r} mapping)')
    body = doc[KEY]
    unknown = sorted(set(map(str, body)) - {'version', 'control', 'covariance', *_NUMBERS})
    if unknown:
        raise ConfigFileError(where, f'unknown key {unknown[0]!r}')
    if body.get('version') != VERSION:
        raise ConfigFileError(where, f'version must be {VERSION}, got {body.get("version")!r}')
    if body.get('control') != control:
        raise ConfigFileError(where, f'the estimate is of {body.get("control")!r}, this '
                                     f'tractor steers by {control!r}')
    missing = [n for n in ('covariance', *_NUMBERS) if n not in body]
    if missing:
        raise ConfigFileError(where, f'{missing[0]} missing')
    out: dict[str, Any] = {n: _number(where, n, body[n]) for n in _NUMBERS}
    cov = body['covariance']
    if not (isinstance(cov, list) and len(cov) == 2 and
            all(isinstance(row, list) and len(row) == 2 for row in cov)):
        raise ConfigFileError(where, 'covariance must be a 2 x 2 list of lists')
    (paa, pab), (pba, pbb) = [[_number(where, 'covariance', v) for v in row] for row in cov]
    if pab != pba or paa < 0.0 or pbb < 0.0 or paa * pbb < pab * pab * (1.0 - 1e-9):
        raise ConfigFileError(where, 'covariance must be symmetric positive semi-definite')
    if out['prior_slope_std'] <= 0.0:
        raise ConfigFileError(where, 'prior_slope_std must be > 0')
    if out['centre'] < 0.0:
        raise ConfigFileError(where, 'centre must be a draft >= 0 N')
    if out['updates'] < 0 or out['updates'] != int(out['updates']):
        raise ConfigFileError(where, 'updates must be a whole number >= 0')
    out['covariance'] = ((paa, pab), (pab, pbb))
    out['updates'] = int(out['updates'])
    return out


def write_estimate_fields(path: str | os.PathLike[str], control: str,
                          fields: Mapping[str, Any]) -> None:
    """Write a field file (the keys of :func:`estimate_fields`), atomically.

    Raises:
        ConfigFileError: the file cannot be written.
    """
    (paa, pab), (_, pbb) = fields['covariance']
    body = {'version': VERSION, 'control': control,
            'offset': float(fields['offset']), 'slope': float(fields['slope']),
            'covariance': [[float(paa), float(pab)], [float(pab), float(pbb)]],
            'centre': float(fields['centre']),
            'prior_slope_std': float(fields['prior_slope_std']),
            'updates': int(fields['updates'])}
    p = Path(path)
    tmp = p.with_name(p.name + '.tmp')
    try:
        tmp.write_text(yaml.safe_dump({KEY: body}, sort_keys=False), encoding='utf-8')
        os.replace(tmp, p)
    except OSError as err:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise ConfigFileError(str(p), err.strerror or str(err)) from err
