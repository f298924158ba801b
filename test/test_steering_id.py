"""The actuator-aware residual observer, the actuator fit and the draft-sensitivity identifier.

Known answers: the simulator's own actuator (:class:`plow_slip_ros.sim.plant.ActuatorState`)
for the observer's model and the fit; data built from y = a + b D for the identifier.
"""
import math
from dataclasses import replace

import numpy as np
import pytest

from plow_slip_ros.errors import ConfigFileError, InputError, ParameterError
from plow_slip_ros.formats.params_file import preset_path
from plow_slip_ros.pipeline.config import load_params
from plow_slip_ros.pipeline.identification import (
    DraftEstimate, DraftIdentifier, IdentificationSettings, IdentificationStatus,
    load_estimate, save_estimate)
from plow_slip_ros.pipeline.observer import ActuatorModel, ActuatorSettings
from plow_slip_ros.pipeline.processor import SlipProcessor
from plow_slip_ros.pipeline.records import NS, SOIL_FIELDS
from plow_slip_ros.pipeline.settings import Settings
from plow_slip_ros.sim.plant import Actuator
from plow_slip_ros.tools.actuator_fit import fit_actuator

T0 = 100 * NS
SIM_DT = 0.002            # [s] the simulator's actuator step
#: The field scenarios' valve without its dead band and play (the node's model has neither).
VALVE = Actuator(0.6, 0.5, dead_time=0.1, time_constant=0.2)


@pytest.fixture(scope='module')
def wheeled():
    return load_params(preset_path('wheeled'))


def _valve_settings(**kw):
    return ActuatorSettings(clamp=math.inf, filter_rate=0.0, dead_time=VALVE.dead_time,
                            time_constant=VALVE.time_constant, rate_limit=VALVE.max_rate,
                            measurement_time_constant=0.0, **kw)


def test_the_actuator_model_follows_the_simulated_valve():
    """A command step and a ramp, held over 50 ms cycles: the model at the cycle stamps is
    the simulator's valve (2 ms steps) at the same instants, within 2 % of the step."""
    model, valve = ActuatorModel(), VALVE.start(0.0, SIM_DT)
    a = _valve_settings()
    errors, raw = [], []
    for k in range(80):
        stamp = T0 + k * 50_000_000
        command = 0.0 if k < 10 else (0.1 if k < 40 else 0.1 - 0.004 * (k - 40))
        measured = valve.position           # what the angle sensor reads at the stamp
        modelled = model.step(stamp, command, a)   # then the command issued now goes in
        errors.append(abs(modelled - measured))
        raw.append(abs(command - measured))
        for _ in range(25):
            valve.step(command)
    assert max(raw) > 0.05                   # the valve lags the command by far
    assert max(errors) < 0.02 * 0.1


def test_the_actuator_model_applies_the_nodes_filter_first():
    """S: the clamp and the rate limit of the node's steering filter act before the valve."""
    model = ActuatorModel()
    a = ActuatorSettings(clamp=0.05, filter_rate=0.2, dead_time=0.0, time_constant=0.0,
                         rate_limit=0.0, measurement_time_constant=0.0)
    out = [model.step(T0 + k * 10_000_000, 0.3, a) for k in range(60)]
    # rate 0.2 rad/s over 10 ms cycles: 0.002 a cycle, one cycle behind; clamped at 0.05
    assert out[1] == 0.0 and out[2] == pytest.approx(0.002)
    assert out[-1] == pytest.approx(0.05)


def _observer_run(params, settings, steps=(6000.0, 12000.0), seconds=8.0):
    """The processor in an open loop where the tractor needs exactly its feed-forward.

    Straight odometry (omega = 0: c_k = 0) and the joint states from the simulator's valve
    driven by the processor's own steering correction; the draft steps at 3 s. Returns the
    observer's r at the cycles and the correction.
    """
    proc = SlipProcessor(params, settings)
    valve = VALVE.start(0.0, SIM_DT)
    rs, corr = [], []
    command = 0.0
    period = 20_000_000                      # 50 Hz, as the simulator's driver
    for k in range(int(seconds * 50)):
        now = T0 + k * period
        draft = steps[0] if k < 150 else steps[1]
        proc.on_odom(now, 'odom', 'base_link', 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 0.0, 0.0,
                     received_ns=now)
        proc.on_joint_state(now, ['front_steering_joint'], [valve.position], received_ns=now)
        proc.on_wrench(now, 'hitch', -draft, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
        out = proc.cycle(now)
        assert out.valid
        command = out.steering_angle_correction
        rs.append(proc.observer_residual[0])
        corr.append(command)
        for _ in range(10):
            valve.step(command)
    return np.array(rs), np.array(corr)


def test_a_feedforward_step_leaves_no_residual_with_the_actuator_model(wheeled):
    """Known answer: the tractor needs exactly the feed-forward, so r must stay where it is.

    The raw subtraction reads the step as slip while the valve has not applied it (r jumps
    by a good part of the step, and with omega = 0 nothing brings it back); with the actuator
    model equal to the valve (and the node's steering low-pass, as c_meas has it) r moves by
    less than 5 % of that.
    """
    base = Settings(adaptation_enabled=False, observer_time_constant=0.1,
                    observer_drift_time_constant=0.0, actuator_dead_time=VALVE.dead_time,
                    actuator_time_constant=VALVE.time_constant,
                    actuator_rate_limit=VALVE.max_rate)
    r_raw, c_raw = _observer_run(wheeled, base)
    r_model, c_model = _observer_run(wheeled, replace(base, observer_actuator_model=True))
    before = slice(140, 150)
    step = c_model[-1] - c_model[before].mean()
    assert abs(step) > 2e-3                                 # the feed-forward step [rad]
    raw_move = np.max(np.abs(r_raw[150:] - r_raw[before].mean()))
    model_move = np.max(np.abs(r_model[150:] - r_model[before].mean()))
    assert raw_move > 0.3 * abs(step)
    assert model_move < 0.05 * raw_move
    # the raw observer has cancelled part of the step for good; the model keeps it whole
    assert abs(c_raw[-1] - c_raw[before].mean()) < 0.8 * abs(step)


def _valve_data(actuator, seconds=30.0, noise=5e-4, seed=3):
    rng = np.random.default_rng(seed)
    valve = actuator.start(0.0, SIM_DT)
    n = int(seconds * 50)
    t = np.arange(n) * 0.02
    command, measured = np.zeros(n), np.zeros(n)
    level, change = 0.0, 0
    for k in range(n):
        if k >= change:
            level, change = rng.uniform(-0.1, 0.1), k + int(rng.integers(25, 100))
        command[k] = level + 0.05 * math.sin(0.7 * t[k])
        measured[k] = valve.position + noise * rng.standard_normal()
        for _ in range(10):
            valve.step(command[k])
    return t, command, measured


def test_the_actuator_fit_recovers_the_simulated_valve():
    """Dead time, lag and rate of the simulator's valve within 10 % from 30 s of 50 Hz data."""
    fit = fit_actuator(*_valve_data(VALVE))
    assert fit.dead_time == pytest.approx(VALVE.dead_time, rel=0.1)
    assert fit.time_constant == pytest.approx(VALVE.time_constant, rel=0.1)
    assert fit.rate_limit == pytest.approx(VALVE.max_rate, rel=0.1)
    assert fit.rms < 1e-3
    slow = fit_actuator(*_valve_data(Actuator(0.6, 0.5, dead_time=0.06, time_constant=0.3),
                                     seed=4))
    assert slow.dead_time == pytest.approx(0.06, rel=0.2)
    assert slow.time_constant == pytest.approx(0.3, rel=0.1)


def test_the_actuator_fit_refuses_bad_data():
    t = np.arange(100) * 0.02
    with pytest.raises(InputError, match='never moves'):
        fit_actuator(t, np.zeros(100), np.zeros(100))
    with pytest.raises(InputError, match='at least'):
        fit_actuator(t[:10], t[:10], t[:10])
    bad = t.copy()
    bad[5] = math.nan
    with pytest.raises(InputError, match='not finite'):
        fit_actuator(t, bad, t)


# -- the identifier ------------------------------------------------------------------------
IDS = IdentificationSettings(time_constant=1.0, forgetting_time=120.0, min_speed=0.5,
                             min_draft=2000.0, max_need_rate=0.05, excitation_time=10.0,
                             min_draft_std=200.0, need_noise=0.004, offset_prior_std=0.02,
                             slope_prior_std=5e-6)


def _feed(ident, drafts, a, b, *, start=0, noise=0.0, seed=1, model_slope=1.4e-6):
    rng = np.random.default_rng(seed)
    for k, d in enumerate(drafts):
        need = a + b * d + noise * rng.standard_normal()
        ident.update(T0 + (start + k) * 50_000_000, d, need, 0.0, 2.0, IDS,
                     lambda _: model_slope)
    return ident


def _drafts(n, seed=2):
    """A slow draft about 12 kN: a first-order process of 2 s, std about 1.5 kN."""
    rng = np.random.default_rng(seed)
    d, out = 0.0, []
    a = math.exp(-0.05 / 2.0)
    for _ in range(n):
        d = a * d + math.sqrt(1 - a * a) * 1500.0 * rng.standard_normal()
        out.append(12000.0 + d)
    return out


def test_the_identifier_recovers_a_known_slope():
    """y = a + b D exactly: the slow filters are linear, so the RLS finds b (0.30 deg/kN)
    from a prior 4x off within 2 % in 60 s, its std below a fifth of the prior's."""
    a, b = 0.004, 5.3e-6   # [rad], [rad/N]: 0.30 deg/kN
    ident = _feed(DraftIdentifier(), _drafts(1200), a, b, noise=0.0)
    est = ident.estimate
    assert est.updates > 40
    assert est.slope == pytest.approx(b, rel=0.02)
    assert est.need(12000.0) == pytest.approx(a + b * 12000.0, abs=2e-4)
    assert est.slope_std < 0.2 * IDS.slope_prior_std and est.confidence > 0.8
    cov = np.array(est.covariance)
    assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) >= 0.0)


def test_the_identifier_gates_and_survives_the_headland():
    """No excitation: no estimate; the plow out (draft 0) for a minute: no update, nothing
    forgotten, the estimate exactly kept; the speed gate likewise."""
    flat = _feed(DraftIdentifier(), [12000.0] * 400, 0.004, 5e-6)
    assert flat.estimate is None and flat.status is IdentificationStatus.NO_EXCITATION
    ident = _feed(DraftIdentifier(), _drafts(1200), 0.004, 5e-6, noise=1e-4)
    _feed(ident, [0.0] * 200, 0.004, 5e-6, start=1200)      # lifted: the slow draft falls
    kept = ident.estimate
    assert kept.updates > 40 and ident.slow[0] < IDS.min_draft
    _feed(ident, [0.0] * 1200, 0.0, 0.0, start=1400)       # the headland: a minute
    assert ident.status is IdentificationStatus.PLOW_OUT and ident.estimate == kept
    ident.update(T0 + 3000 * 50_000_000, 12000.0, 0.01, 0.0, 0.1, IDS, lambda _: 0.0)
    assert ident.status is IdentificationStatus.SLOW and ident.estimate == kept
    ident.update(T0 + 3001 * 50_000_000, 12000.0, None, 0.0, 2.0, IDS, lambda _: 0.0)
    assert ident.status is IdentificationStatus.NO_CONTROL and ident.estimate == kept


def test_the_feedforward_follows_the_draft_by_its_confidence():
    """c_ff(0) + w b D: nothing of the draft at the prior (w = 0), all of it when known."""
    prior = DraftEstimate(0.0, 5e-6, ((4e-4, 0.0), (0.0, 25e-12)), 12000.0, 5e-6)
    assert prior.confidence == 0.0
    assert DraftIdentifier(prior).feedforward(0.001, 12000.0) == 0.001
    known = replace(prior, covariance=((4e-4, 0.0), (0.0, 0.0)))
    assert DraftIdentifier(known).feedforward(0.001, 12000.0) == pytest.approx(
        0.001 + 5e-6 * 12000.0)
    half = replace(prior, covariance=((4e-4, 0.0), (0.0, (2.5e-6) ** 2)))
    assert half.confidence == pytest.approx(0.5)
    assert DraftIdentifier().feedforward(0.002, 12000.0) == 0.002   # no estimate yet


def test_the_estimate_file_round_trips_and_bad_files_are_one_line(tmp_path):
    est = DraftEstimate(0.0071, -1.8e-7, ((1e-6, 2e-11), (2e-11, 4e-14)), 11800.0, 5e-6, 57)
    path = tmp_path / 'field.yaml'
    save_estimate(str(path), 'steering_angle', est)
    assert load_estimate(str(path), 'steering_angle') == est
    with pytest.raises(ConfigFileError, match='steers by'):
        load_estimate(str(path), 'track_speed_ratio')
    cases = {
        'missing': (None, 'no such file'),
        'notyaml': ('a: [', 'not valid YAML'),
        'other': ('foo: 1\n', 'not a draft estimate'),
        'nan': (path.read_text().replace('slope: -1.8e-07', 'slope: .nan'), 'finite'),
        'cov': (path.read_text().replace('- 4.0e-14', '- -4.0e-14'), 'positive'),
        'version': (path.read_text().replace('version: 1', 'version: 2'), 'version'),
    }
    for name, (text, message) in cases.items():
        p = tmp_path / f'{name}.yaml'
        if text is not None:
            p.write_text(text)
        with pytest.raises(ConfigFileError, match=message) as err:
            load_estimate(str(p), 'steering_angle')
        assert '\n' not in str(err.value)


def test_the_processor_publishes_and_loads_the_estimate(wheeled, tmp_path):
    """identification.enabled needs the observer; ~/soil_estimate carries the draft fields;
    a saved estimate loads through identification.estimate_file (a bad one is refused)."""
    with pytest.raises(ParameterError, match='observer.time_constant'):
        Settings(identification_enabled=True)
    est = DraftEstimate(0.0071, 3e-6, ((1e-6, 0.0), (0.0, 1e-14)), 11800.0, 5e-6, 57)
    path = tmp_path / 'field.yaml'
    save_estimate(str(path), 'steering_angle', est)
    s = Settings(adaptation_enabled=False, observer_time_constant=0.1,
                 observer_drift_time_constant=0.0, identification_enabled=True,
                 identification_estimate_file=str(path))
    proc = SlipProcessor(wheeled, s)
    assert proc.draft_estimate == est
    out = None
    for k in range(40):
        now = T0 + k * 20_000_000
        proc.on_odom(now, 'odom', 'base_link', 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 0.0, 0.0,
                     received_ns=now)
        proc.on_joint_state(now, ['front_steering_joint'], [0.0], received_ns=now)
        proc.on_wrench(now, 'hitch', -12000.0, 0.0, 0.0, 0.0, 0.0, 0.0, received_ns=now)
        out = proc.cycle(now)
    assert out.soil is not None
    values = dict(zip(SOIL_FIELDS, out.soil.as_tuple()))
    assert values['draft_slope'] == est.slope and values['draft_centre'] == est.centre
    assert values['draft_confidence'] == pytest.approx(est.confidence)
    assert values['draft_status'] == IdentificationStatus.NO_EXCITATION.value
    # the feed-forward is c_ff(0) + w b D (no excitation: the estimate is the loaded one)
    zero = proc._zero_load_feedforward(wheeled.control.steering_angle, (0.0, 0.0, 0.0))
    assert out.steering_angle_correction - proc.observer_residual[0] == pytest.approx(
        zero + est.confidence * est.slope * 12000.0, abs=1e-9)
    path.write_text('plow_slip_draft_estimate: {version: 1}\n')
    with pytest.raises(ConfigFileError, match='field.yaml'):
        SlipProcessor(wheeled, s)


def test_the_identified_slope_on_a_short_rigid_plow_pass():
    """One shortened closed-loop pass (60 m, rigid plow, seed 1) against the simulator's
    own answer (PlantView: the steady need's regression on the draft and its local slope).

    Measured: 0.38 deg/kN identified, 0.47 regression, 0.89 local: the identified slope has
    the plant's sign, is confident and within 25 % of what the draft's variation shows; the
    local slope is out of its reach (the soil moves the draft and the grip together; the
    issue's 20 % of the local slope is not met, docs/model.md §8b).
    """
    from bench_modules import bench_module
    bench = bench_module('identification')
    (row,) = bench.slope_run('field_wheeled_rigid_plow', 1, points=(('60 m', 5.0, 60.0),))
    assert row['updates'] > 10 and row['confidence'] > 0.5
    assert row['node'] > 0.0 and row['local'] > 0.0
    assert row['node'] == pytest.approx(row['regression'], rel=0.25)
    assert row['node'] < 0.6 * row['local']     # the gap the bench reports (docs/model.md §8b)
