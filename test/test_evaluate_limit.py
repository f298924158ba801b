"""The evaluation against the limit: the oracle, the faults, the identified slope, the targets."""
from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import pytest

import numpy as np

from plow_slip_ros.cli.evaluate import format_table
from plow_slip_ros.cli.main import main
from plow_slip_ros.pipeline.records import FaultReason
from plow_slip_ros.sim import get_scenario, run
from plow_slip_ros.sim.plant import Actuator
from plow_slip_ros.sim.sensors import FaultWindow, Measurement
from plow_slip_ros.tools import evaluate as ev
from plow_slip_ros.tools import scoring
from plow_slip_ros.tools.controllers import (
    EPOCH_NS, OracleFeedForward, SolverFailureBurst, identified_slope)
from plow_slip_ros.tools.evaluate import ControllerSettings
from plow_slip_ros.tools.tuning import (
    TuningConfig, complete_tool_offsets, differences, settings_from)
from plow_slip_ros.sim.driver import ABLine, PurePursuit

ROOT = Path(__file__).resolve().parent.parent


def measurement(**kw: float) -> Measurement:
    values = dict(t=0.0, x=0.0, y=0.0, heading=0.0, roll=0.0, u=2.0, v=0.0, yaw_rate=0.0,
                  gyro_z=0.0, force_x=-9000.0, force_y=1000.0, torque_z=0.0, draft=9000.0,
                  steering_angle=0.0, track_speed_ratio=0.0)
    values.update(kw)
    return Measurement(**values)


# -- the oracle -------------------------------------------------------------------------------
def test_the_oracle_models_the_actuator_it_subtracts() -> None:
    """A(c_ff) of a unit step at t = 0: 0 until the dead time 0.1 s, then 1 - exp(-(t - 0.1)/0.2).

    (The lag integrates from the sample that passes the dead time.)
    """
    oracle = OracleFeedForward(PurePursuit(ABLine(), 4.0),
                               Actuator(0.6, 0.5, dead_time=0.1, time_constant=0.2))
    values = {}
    for k in range(31):
        t = 0.02 * k
        values[round(t, 2)] = oracle.actuate(t, 1.0)
    assert values[0.08] == 0.0
    # the dead time passes at the sample t = 0.1 s; the lag integrates from there, sampled
    assert values[0.3] == pytest.approx(1.0 - math.exp(-0.2 / 0.2), abs=0.06)
    assert values[0.6] == pytest.approx(1.0 - math.exp(-0.5 / 0.2), abs=0.03)
    ideal = OracleFeedForward(PurePursuit(ABLine(), 4.0), Actuator(0.6, 0.5))
    assert ideal.actuate(0.0, 0.3) == 0.3


def test_the_oracle_feeds_the_plants_steady_need_and_its_observer_sees_only_the_rest() -> None:
    """On the idealised furrow the oracle's c_ff is the plant's steady need at the true draft,
    and its observer's d, what the tractor needs beyond it, is near zero; it holds the line
    better than the same observer without the need."""
    sc = get_scenario('wheeled_furrow')
    settings = ControllerSettings(yaw_time_constant=0.5, oracle_time_constant=0.05)
    oracle = ev.make_driver(ev.ORACLE, sc, settings)
    assert oracle.need_time_constant == 0.05
    assert isinstance(oracle, OracleFeedForward) and oracle.dead_time == 0.0
    views = []
    run(sc, 15.0, 1, oracle, on_sample=lambda s: views.append(s.plant))
    need = views[-1].steady_need()
    assert oracle.needs == len(views) and oracle.failures == 0
    assert oracle.feedforward == pytest.approx(need, abs=0.05 * abs(need))
    assert abs(oracle.disturbance) < 0.2 * abs(need)
    with_need = ev.run_controller(sc, ev.ORACLE, 1, settings, 25.0)
    without = ev.run_controller(sc, 'yaw_observer', 1, settings, 25.0)
    assert with_need['c']['rms'] < without['c']['rms']
    assert with_need['oracle']['needs'] > 0


# -- faults -----------------------------------------------------------------------------------
def test_a_solver_failure_window_is_a_burst_of_20_starved_solves() -> None:
    burst = SolverFailureBurst((FaultWindow('solver_failure', 1.0, 0.4),))
    start = EPOCH_NS + 1_000_000_000
    assert not burst(start - 1)
    assert [burst(start + k) for k in range(25)] == [True] * 20 + [False] * 5
    assert burst.starved == 20


def test_a_wrench_dropout_feeds_no_wrench() -> None:
    sc = get_scenario('field_wheeled_fault')
    ff = ev.make_driver('feedforward', sc)
    assert len(ff.samples(EPOCH_NS, measurement())) == 4
    assert [type(s).__name__ for s in ff.samples(EPOCH_NS, measurement(wrench_age=0.02))] \
        == ['OdomSample', 'ImuSample', 'JointStateSample']


@pytest.fixture(scope='module')
def faulty_pass():
    """A feed-forward pass with a 2 s wrench dropout at 3 s and a solver burst at 6 s."""
    sc = replace(get_scenario('field_wheeled_fault'),
                 faults=(FaultWindow('wrench_dropout', 3.0, 2.0),
                         FaultWindow('solver_failure', 6.0, 0.4)))
    ff = ev.make_driver('feedforward', sc, ControllerSettings(observer_time_constant=0.1))
    ff.identify_at = [3.0]
    outs = []
    run(sc, 8.0, 1, ff,
        on_sample=lambda s: outs.append((s.t, ff.last_output, s.measurement.wrench_age)))
    return ff, outs


def test_faults_are_real_faults_and_the_controller_applies_the_soft_fade(faulty_pass) -> None:
    """The dropout: no wrench for the processor, the watchdog faults at timeout.wrench (stale),
    the correction holds, then fades to zero; the burst: exactly 20 cycles fail in the solver
    (SOLVER_FAILED, holding); the controller applies the held values."""
    ff, outs = faulty_pass
    stats = ff.stats()
    assert stats['starved_solves'] == 20 and stats['faults']['solver failed'] == 20
    assert stats['faults']['input stale'] > 0
    stale = [(t, o) for t, o, _ in outs if o is not None and
             o.fault_reason is FaultReason.INPUT_STALE]
    # the watchdog runs a cycle after timeout.wrench (0.5 s) without one; that cycle may
    # still find the last wrench fresh: the fault comes 0.5-1 s after the last sample
    assert stale and 3.5 - 0.03 <= stale[0][0] <= 4.0 + 0.03
    last_valid = [o for t, o, _ in outs if o is not None and o.valid and t < stale[0][0]][-1]
    held = [o for _, o in stale if o.failsoft == 'holding']
    assert held and all(o.steering_angle_correction == last_valid.steering_angle_correction
                        for o in held)
    assert all(ff.value_of(o) == o.steering_angle_correction for o in held)
    assert {o.failsoft for _, o in stale} >= {'holding', 'fading', 'zero'}
    burst = [o for t, o, _ in outs if o is not None and
             o.fault_reason is FaultReason.SOLVER_FAILED]
    assert burst[0].failsoft == 'holding' and burst[0].stamp_ns >= EPOCH_NS + 5_000_000_000
    assert all(age > 0.0 for t, _, age in outs if 3.01 <= t < 4.99)


def test_the_identification_check_sees_the_plants_slope_and_no_node_slope(faulty_pass) -> None:
    """At the check point the plant's true draft slope is there; the node publishes none yet:
    "not identified" (the steering branch's slope, once there, is read from the output)."""
    ff, _ = faulty_pass
    (check,) = ff.identification
    assert check['at'] == 3.0 and check['plant_slope'] is not None
    assert math.isfinite(check['plant_slope']) and check['node_slope'] is None
    scores = scoring.identification_scores('field_wheeled_furrow',
                                           [{'processor': {'identification': [check]}}])
    assert scores['status'] == 'not identified' and scores['checks'][0]['met'] is None


def test_identified_slope_is_read_from_the_soil_record_or_the_output() -> None:
    assert identified_slope(None) is None
    soil = SimpleNamespace(draft_slope=2e-6, draft_slope_std=1e-7)
    assert identified_slope(SimpleNamespace(soil=soil)) == (2e-6, 1e-7)
    assert identified_slope(SimpleNamespace(soil=None, draft_slope=3e-6)) == (3e-6, None)
    assert identified_slope(SimpleNamespace(soil=SimpleNamespace(draft_slope=math.nan))) \
        is None
    # the steering branch's SoilRecord: 0 with no update (identification off or not yet)
    idle = SimpleNamespace(draft_slope=0.0, draft_slope_std=0.0, draft_updates=0.0)
    assert identified_slope(SimpleNamespace(soil=idle)) is None
    busy = SimpleNamespace(draft_slope=4e-6, draft_slope_std=1e-6, draft_updates=12.0)
    assert identified_slope(SimpleNamespace(soil=busy)) == (4e-6, 1e-6)


# -- scores with known answers ----------------------------------------------------------------
def test_window_peaks_and_the_peak_a_fault_adds() -> None:
    time = np.arange(0.0, 30.0, 0.5)
    clean = np.full(time.size, 0.01)
    faulty = clean.copy()
    faulty[time == 12.0] = 0.025       # 2 s after the window's end: inside the settle time
    faulty[time == 25.0] = 0.5         # beyond end + FAULT_SETTLE
    w = FaultWindow('wrench_dropout', 8.0, 2.0)
    assert scoring.window_peaks(time, faulty, [w]) == [pytest.approx(0.025)]
    runs = [{'fault_peaks_c': scoring.window_peaks(time, faulty, [w])},
            {'fault_peaks_c': scoring.window_peaks(time, clean, [w])}]
    clean_runs = [{'fault_peaks_c': [0.01]}, {'fault_peaks_c': [0.01]}]
    (out,) = scoring.fault_scores([w], runs, clean_runs).values()
    assert out['added'] == [pytest.approx(0.015), pytest.approx(0.0)]
    assert out['added_max'] == pytest.approx(0.015) and out['met'] is False
    assert out['added_mean'] == pytest.approx(0.0075)


def test_identified_slopes_within_20_percent() -> None:
    rows = [[{'at': 100.0, 'plant_slope': 1e-6, 'node_slope': 1.1e-6}],
            [{'at': 100.0, 'plant_slope': 1e-6, 'node_slope': 1.3e-6}]]
    runs = [{'processor': {'identification': r}} for r in rows]
    out = scoring.identification_scores('field_wheeled_rigid_plow', runs)
    (check,) = out['checks']
    assert out['status'] == 'identified' and check['within'] == 1 and check['met'] is False
    assert check['ratios'] == [pytest.approx(1.1), pytest.approx(1.3)]
    other = scoring.identification_scores('field_wheeled_soil_change', runs)
    assert other['checks'][0]['met'] is None     # reported, not scored there
    assert scoring.identification_scores('x', [{}])['status'] == 'not reached'


def test_targets_against_the_best_peer_and_the_oracle() -> None:
    def entry(rms: float, peak: float) -> dict:
        side = {'rms_mean': rms, 'p95': 2 * rms, 'peak_draft_step': peak}
        return {'c': dict(side), 'plow': dict(side), 'activity_per_100m': 1.0}
    metrics = {'integral': entry(0.05, 0.04), 'yaw_observer': entry(0.02, 0.02),
               'sideslip_observer': entry(0.03, 0.03), 'feedforward': entry(0.019, 0.0175),
               ev.ORACLE: entry(0.018, 0.017)}
    rigid = scoring.targets('wheeled', metrics, scenario='field_wheeled_rigid_plow')
    assert rigid['rms_c'] == {'ratio': pytest.approx(0.95), 'limit': 1.0,
                              'best_peer': 'yaw_observer',
                              'oracle_ratio': pytest.approx(0.019 / 0.018),
                              'oracle_limit': None, 'met': True}
    step = rigid['draft_step_peak_c']
    assert step['ratio'] == pytest.approx(0.875) and step['limit'] == 0.9
    assert step['oracle_ratio'] == pytest.approx(0.0175 / 0.017) and step['met'] is True
    assert rigid['p95_c']['met'] is None and rigid['met'] is True
    swaying = scoring.targets('wheeled', metrics, scenario='field_wheeled_draft_step')
    assert swaying['draft_step_peak_c']['met'] is None   # the 0.9x / 1.05x: rigid plow only
    metrics['feedforward'] = entry(0.021, 0.0175)
    assert scoring.targets('wheeled', metrics, scenario='x')['met'] is False


# -- passes, scenarios, tuning ----------------------------------------------------------------
def test_every_field_scenario_is_evaluated_and_quick_passes_reach_the_faults() -> None:
    from plow_slip_ros.sim.scenarios import FIELD_SCENARIOS
    assert set(ev.DEFAULT_SCENARIOS) == set(FIELD_SCENARIOS)
    assert set(ev.TUNING_SCENARIOS) < set(ev.DEFAULT_SCENARIOS)
    fault = get_scenario('field_wheeled_fault')
    # (60.4 s + 10 s) at V_t = 2.2 m/s: 154.9 m, rounded up to 155 m
    assert ev.reaching_length(ev.quick_scenario(fault)) == 155.0
    assert ev.identify_at(get_scenario('field_wheeled_draft_step')) == (100.0, 250.0)
    assert ev.without_faults(fault).faults == () and ev.without_faults(fault).name == fault.name


def test_a_stale_cache_names_what_differs_and_gets_its_missing_tool_offsets(tmp_path) -> None:
    """``--tuning FILE`` with an entry of another configuration: used as it is, STALE in the
    log and the JSON; the oracle's missing tool offset is measured on the entry's runs."""
    config = TuningConfig(scenarios=('wheeled_furrow',), seeds=(101,), length=20.0,
                          stages={'integral': ({'integral_gain': (0.5,)},)})
    entry = {'config': {**json.loads(json.dumps(config.key())), 'version': 3},
             'kinds': {'wheeled': {'integral': {'best': {'integral_gain': 0.5},
                                                'objective': 0.0, 'trials': []}}},
             'tool_offsets': {'wheeled': {c: 0.01 for c in ev.CONTROLLERS if c != ev.ORACLE}}}
    assert differences(entry, config) == ['version']
    done, added = complete_tool_offsets(entry, kinds=['wheeled'], jobs=1)
    assert added == [('wheeled', ev.ORACLE)]
    assert set(done['tool_offsets']['wheeled']) == set(ev.CONTROLLERS)
    assert done['tool_offsets']['wheeled']['tracker'] == 0.01
    assert complete_tool_offsets(done, kinds=['wheeled'], jobs=1)[1] == []
    cache = tmp_path / 'old.json'
    cache.write_text(json.dumps({'entries': [entry]}), encoding='utf-8')
    import contextlib
    import io
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        assert main(['evaluate', '--scenario', 'wheeled_furrow', '--seeds', '1', '--length',
                     '20', '--tuning', str(cache), '--jobs', '1', '--json',
                     '--out', str(tmp_path / 'o')]) == 0
    summary = json.loads(buf.getvalue())
    assert 'STALE' in err.getvalue() and 'version' in summary['tuning_stale']
    assert 'oracle_feedforward (wheeled)' in err.getvalue()
    (sc,) = summary['scenarios']
    assert ev.ORACLE in sc['controllers'] and sc['settings']['integral_gain'] == 0.5
    assert sc['targets']['rms_c']['oracle_ratio'] is not None
    text = format_table(summary)
    assert '| ours / best peer | limit | best peer | ours / oracle | limit | met |' in text
    assert '| wheeled_furrow | feedforward | not reached (not scored) |' in text
    assert not (tmp_path / 'o' / 'tuning.json').exists()
    assert settings_from(done)['wheeled'].tool_offsets[ev.ORACLE] is not None
