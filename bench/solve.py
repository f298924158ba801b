"""Benchmark of the equilibrium solver (issue: physics core, performance).

One run measures, for each preset, with the compiled kernels (``PLOW_SLIP_KERNELS``'s default;
:func:`plow_slip_ros.model.warm_up` first, so no compilation is timed):
- warm-started solves on a slowly varying draft (the previous cycle's state as the guess):
  p50 and p99 wall time and thread CPU time (the machine may be shared: the CPU time leaves
  out the time the thread waited for a core), residual evaluations per solve; the same with
  the numpy reference kernels (``PLOW_SLIP_KERNELS=reference``);
- the cold-start time;
- agreement of the default quadrature with a 4x-resolution run of the same model;
- a straightforward reference implementation of the same equations with
  ``scipy.integrate.dblquad`` + ``scipy.optimize.root`` (bench/reference.py, warm-started too),
  its time per solve (thread CPU time) and its agreement with ours.

Targets: warm p50 <= 50 us; the reference's time per solve >= 1000x the warm p99. The load
average at the start and the end is reported.

Usage: ``.venv/bin/python bench/solve.py [--solves N] [--reference-solves M] [--json]``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np
from reference import reference_solve   # bench/reference.py (run as bench/solve.py)

from plow_slip_ros.formats.params_file import preset_path
from plow_slip_ros.pipeline.config import load_params
from plow_slip_ros.model import HitchLoad, SlipModel, warm_up
from plow_slip_ros.model.contact import Quadrature

PLOW = {'wheeled': 12000.0, 'tracked': 15000.0}   # [N] plow resultant of each preset


def rel(a: float, b: float) -> float:
    """Relative difference |a - b| / |b|."""
    return abs(a - b) / max(abs(b), 1e-300)


def bench_preset(name: str, solves: int, reference_solves: int) -> dict:
    """All figures for one preset."""
    params = load_params(preset_path(name))
    model = SlipModel(params, kernels='compiled')
    base = PLOW[name]
    loads = [HitchLoad.plow(params, base * (1 + 0.1 * math.sin(2 * math.pi * i / 500)))
             for i in range(solves)]
    # cold start (a fresh model each time, so nothing is cached)
    cold = []
    for _ in range(20):
        fresh = SlipModel(params)
        t = time.perf_counter()
        state = fresh.solve(loads[0])
        cold.append(time.perf_counter() - t)
    # warm starts
    times, cpu, nfev = [], [], []
    state = model.solve(loads[0])
    states = []
    for load in loads:
        c = time.thread_time()
        t = time.perf_counter()
        state = model.solve(load, state)
        times.append(time.perf_counter() - t)
        cpu.append(time.thread_time() - c)
        nfev.append(state.solver.nfev)
        states.append(state)
    assert all(s.success for s in states)
    # the same solves with the numpy reference kernels
    numpy_model = SlipModel(params, kernels='reference')
    numpy_times, numpy_cpu = [], []
    state = numpy_model.solve(loads[0])
    for load in loads:
        c = time.thread_time()
        t = time.perf_counter()
        state = numpy_model.solve(load, state)
        numpy_times.append(time.perf_counter() - t)
        numpy_cpu.append(time.thread_time() - c)
    # 4x resolution on a sample of the same loads
    fine = SlipModel(params, Quadrature().refined(4))
    agree = []
    for i in range(0, solves, max(1, solves // 50)):
        f = fine.solve(loads[i])
        s = states[i]
        agree.append(max(rel(s.curvature, f.curvature),
                         rel(s.longitudinal_slip, f.longitudinal_slip)))
    # straightforward dblquad + root reference, warm-started from the previous solution
    ref_times, ref_agree = [], []
    x = states[0].solver.x.copy()
    for i in range(reference_solves):
        load = loads[i * (solves // max(reference_solves, 1))]
        t = time.thread_time()
        sol = reference_solve(model, load, x)
        ref_times.append(time.thread_time() - t)
        x = sol.x
        ours = model.solve(load)
        k_ref = sol.x[2] / model.length_scale
        ref_agree.append(max(rel(ours.yaw_rate_per_speed, k_ref),
                             rel(ours.longitudinal_slip, sol.x[0])))
    # the same reference from a cold start at (delta, nu, k l) = (0.05, 0, 0), as a
    # straightforward script would begin
    cold_ref, cold_ok = [], []
    for i in range(reference_solves):
        load = loads[i * (solves // max(reference_solves, 1))]
        t = time.thread_time()
        sol = reference_solve(model, load, np.array([0.05, 0.0, 0.0]))
        cold_ref.append(time.thread_time() - t)
        cold_ok.append(bool(sol.success) and float(np.linalg.norm(sol.fun)) < 1e-6)
    p50, p99 = np.percentile(times, [50, 99])
    c50, c99 = np.percentile(cpu, [50, 99])
    n50, n99 = np.percentile(numpy_times, [50, 99])
    nc50, nc99 = np.percentile(numpy_cpu, [50, 99])
    ref = float(np.median(ref_times)) if ref_times else math.nan
    return {
        'preset': name, 'solves': solves,
        'warm_p50_us': 1e6 * p50, 'warm_p99_us': 1e6 * p99,
        'warm_cpu_p50_us': 1e6 * c50, 'warm_cpu_p99_us': 1e6 * c99,
        'numpy_warm_p50_us': 1e6 * n50, 'numpy_warm_p99_us': 1e6 * n99,
        'numpy_warm_cpu_p50_us': 1e6 * nc50, 'numpy_warm_cpu_p99_us': 1e6 * nc99,
        'residual_evaluations_per_solve': float(np.mean(nfev)),
        'cold_start_ms_median': 1e3 * float(np.median(cold)),
        'agreement_with_4x_resolution_max_rel': float(max(agree)),
        'reference_dblquad_root_s_per_solve': ref,
        'reference_agreement_max_rel': float(max(ref_agree)) if ref_agree else math.nan,
        'speedup_reference_over_warm_p99': ref / p99 if ref_times else math.nan,
        'speedup_reference_over_warm_cpu_p99': ref / c99 if ref_times else math.nan,
        'reference_cold_s_per_solve': float(np.median(cold_ref)) if cold_ref else math.nan,
        'reference_cold_converged': f'{sum(cold_ok)}/{len(cold_ok)}',
        'speedup_cold_reference_over_warm_p99': (float(np.median(cold_ref)) / p99
                                                 if cold_ref else math.nan),
    }


def main() -> None:
    """Run the benchmark and print a table (or JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--solves', type=int, default=5000)
    ap.add_argument('--reference-solves', type=int, default=3)
    ap.add_argument('--json', action='store_true')
    args = ap.parse_args()
    warm = warm_up()
    load_before = os.getloadavg()[0]
    rows = [bench_preset(n, args.solves, args.reference_solves) for n in ('wheeled', 'tracked')]
    for r in rows:
        r['warm_up_s'] = warm
        r['load_average_before_after'] = f'{load_before:.1f}/{os.getloadavg()[0]:.1f}'
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    keys = list(rows[0])[2:]
    print(f"{'':40s}" + ''.join(f'{r["preset"]:>14s}' for r in rows))
    for k in keys:
        print(f'{k:40s}' + ''.join(f'{r[k]:14.4g}' if isinstance(r[k], float)
                                   else f'{r[k]!s:>14s}' for r in rows))


if __name__ == '__main__':
    main()
