"""Seeded fuzz of the parameter-file loader: any file is read or refused with our errors.

Random YAML documents (random trees, random trees under ``/**: ros__parameters:``, the wheeled
preset with one value replaced by a random one, random YAML-ish token soups) and random bytes:
:func:`read_parameter_file`, :func:`load_params` and :func:`load_node_config` return, or raise
ConfigFileError / ParameterError with a one-line message, never another exception.
"""
import tempfile
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from param_files import params_text, preset_flat
from plow_slip_ros.errors import ConfigFileError, ParameterError
from plow_slip_ros.formats.params_file import read_parameter_file
from plow_slip_ros.pipeline.config import load_node_config, load_params

FUZZ = settings(max_examples=150, deadline=None, database=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
PRESET = preset_flat('wheeled')
NAMES = sorted(PRESET) + ['tractor.colour', 'cycle.speed', 'use_sim_time', 'soil.left']

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-10 ** 400, max_value=10 ** 400),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=20),
    st.sampled_from(['wheeled', 'tracked', 'locked', 'wrench', 'timer', 'exact', '/**']))
trees = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4),
    st.dictionaries(st.one_of(st.text(max_size=8), st.integers(), st.sampled_from(
        ['/**', 'plow_slip', 'ros__parameters', 'tractor', 'mass'])), inner, max_size=4)),
    max_leaves=30)
tokens = st.lists(st.sampled_from(
    ['/**:', 'plow_slip:', '  ', '    ', 'ros__parameters:', '\n', 'tractor:', 'mass:',
     ' 4000.0', ' &a', ' *a', '<<:', ' [', ']', ' {', '}', ',', '- ', '? ', '!!python/none',
     '!!binary', ' |', '"', "'", '#', '---', '...', '%YAML 1.1', '\t', ' 1e999', ' ~',
     ' 2001-13-45', ' 0x1F', ' .nan', ' 99999999999999999999999999']), max_size=40)


def _check(text_or_bytes):
    """Every route on one file: a result, or one of our errors on one line."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'fuzz.yaml'
        if isinstance(text_or_bytes, bytes):
            path.write_bytes(text_or_bytes)
        else:
            path.write_text(text_or_bytes, encoding='utf-8', errors='surrogatepass')
        for read in (read_parameter_file, load_params, load_node_config):
            try:
                read(path)
            except (ConfigFileError, ParameterError) as err:
                assert '\n' not in str(err) and len(str(err)) < 2000, str(err)[:300]


def _dump(doc):
    try:
        return yaml.safe_dump(doc, allow_unicode=True)
    except (yaml.YAMLError, ValueError, OverflowError):
        return yaml.safe_dump(repr(doc))


@FUZZ
@given(trees)
def test_random_documents(doc):
    _check(_dump(doc))


@FUZZ
@given(st.dictionaries(st.sampled_from(NAMES), trees, max_size=6),
       st.sampled_from(['/**', 'plow_slip', '/ns/plow_slip', 'other']))
def test_random_parameters_under_a_node_key(doc, top):
    _check(_dump({top: {'ros__parameters': doc}}))


@FUZZ
@given(st.sampled_from(sorted(PRESET)), scalars)
def test_the_preset_with_one_random_value(name, value):
    _check(params_text({**PRESET, name: value}))


@FUZZ
@given(tokens)
def test_random_yaml_tokens(parts):
    _check(''.join(parts))


@FUZZ
@given(st.binary(max_size=300))
def test_random_bytes(data):
    _check(data)
