"""Bench building blocks without a bus: parameters, delay estimation, prediction, actuator,
dampers, loop pacing."""
from __future__ import annotations

import math
from pathlib import Path
import threading

import pytest

from panto_ros.bench.bridge import BRIDGE_SCHEMA
from panto_ros.bench.canio import run_periodic
from panto_ros.bench.dampers import (
    BilinearDamper, LinearDamper, damper_force, make_builtin_damper, resolve_damper,
)
from panto_ros.bench.delay import DelayEstimator, ForwardPredictor
from panto_ros.bench.emulator import EMULATOR_SCHEMA, SecondOrderActuator, _expm2
from panto_ros.bench.params import flatten, load_params_file, resolve, unflatten
from panto_ros.errors import BenchInitializationError, ParameterError

YAML = Path(__file__).resolve().parents[1] / 'config' / 'bench.yaml'


# ---- parameters --------------------------------------------------------------------------------

def test_nested_and_dotted_parameters_are_equivalent() -> None:
    nested = {'can': {'interface': 'socketcan', 'channel': 'vcan0'}, 'limits': {'stroke_m': 0.05}}
    dotted = {'can.interface': 'socketcan', 'can.channel': 'vcan0', 'limits.stroke_m': 0.05}
    a = resolve(BRIDGE_SCHEMA, nested, 'damper_bridge_node')
    assert a == resolve(BRIDGE_SCHEMA, dotted, 'damper_bridge_node')
    assert a == resolve(BRIDGE_SCHEMA, {'damper_bridge_node': {'ros__parameters': nested}},
                        'damper_bridge_node')
    assert a['limits.velocity_m_s'] == 1.5  # default filled in
    assert unflatten(flatten(nested)) == nested
    assert flatten({'cases': {2: {'C0': 1.0}}}) == {'cases.2.C0': 1.0}


@pytest.mark.parametrize('params, match', [
    ({'limits': {'strok_m': 0.05}}, r'limits\.strok_m.*unknown parameter'),
    ({'limits': {'stroke_m': 'big'}}, 'expected a number'),
    ({'limits': {'stroke_m': math.nan}}, 'must be finite'),
    ({'limits': {'stroke_m': 0.2}}, r'must be <= 0\.08'),
    ({'limits': {'stroke_m': 0.0}}, 'must be > 0'),
    ({'limits': {'stroke_m': True}}, 'expected a number'),
    ({'can': {'bitrate': 5e5}}, 'expected an integer'),
    ({'compensation': {'source': 'guess'}}, 'expected one of'),
    ({'delay': {'enabled': 1}}, 'expected a bool'),
    ({'can': 'vcan0'}, 'unknown parameter'),
])
def test_bad_parameters_name_the_key(params: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match) as info:
        resolve(BRIDGE_SCHEMA, params, 'damper_bridge_node')
    assert isinstance(info.value, ValueError)
    assert info.value.key.startswith('damper_bridge_node.')


def test_parameter_file_has_valid_sections_for_both_nodes() -> None:
    pytest.importorskip('yaml')
    from panto_ros.bench.launch import split_node_parameters

    bridge, embedded = split_node_parameters(flatten(load_params_file(str(YAML),
                                                                      'damper_bridge_node')))
    assert embedded is None  # emulator.enabled: false
    emulator = load_params_file(str(YAML), 'bench_emulator')
    full_bridge = resolve(BRIDGE_SCHEMA, bridge, 'damper_bridge_node')
    full_emu = resolve(EMULATOR_SCHEMA, emulator, 'bench_emulator')
    # the file documents every parameter of the schemas (no silent defaults)
    assert set(flatten(bridge)) == {k for k in BRIDGE_SCHEMA}
    assert set(flatten(emulator)) | {'damper.params', 'damper.overrides'} == set(EMULATOR_SCHEMA)
    assert full_bridge['watchdog.feedback_timeout_s'] == 0.010
    assert full_emu['actuator.transport_delay_s'] == 0.003
    with pytest.raises(ParameterError, match='no "nobody'):
        load_params_file(str(YAML), 'nobody')


# ---- delay estimator ---------------------------------------------------------------------------

def _multisine(t: float) -> float:
    return (0.01 * math.sin(2 * math.pi * 1.3 * t) + 0.004 * math.sin(2 * math.pi * 4.7 * t)
            + 0.0015 * math.sin(2 * math.pi * 11.3 * t + 0.4))


@pytest.mark.parametrize('delay_s', [0.0021, 0.003, 0.0075, 0.0149])
def test_delay_estimator_recovers_a_pure_delay(delay_s: float) -> None:
    dt = 0.001
    est = DelayEstimator(dt, window_s=0.5, block_s=0.1, max_delay_s=0.03)
    for n in range(800):
        t = n * dt
        est.push(_multisine(t) + 0.02, _multisine(t - delay_s) + 0.02)  # with a DC offset
    e = est.estimate
    assert e.valid and e.correlation > 0.99
    assert e.delay_s == pytest.approx(delay_s, abs=0.1e-3)
    assert e.windows == 3  # 30 samples fill the lag history, then 7 blocks: windows at 5, 6, 7


def test_delay_estimator_needs_excitation_and_a_clear_peak() -> None:
    dt = 0.001
    est = DelayEstimator(dt, window_s=0.2, block_s=0.1, max_delay_s=0.02, min_excitation_m=2e-4)
    for n in range(400):
        est.push(1e-5 * math.sin(n * 0.05), 1e-5 * math.sin(n * 0.05))
    assert not est.estimate.valid and 'excitation' in est.estimate.reason
    assert math.isnan(est.estimate.delay_s)
    est.reset()
    for n in range(400):  # delay 40 ms beyond max_delay: peak at the edge
        t = n * dt
        est.push(_multisine(t), _multisine(t - 0.04))
    assert not est.estimate.valid
    with pytest.raises(ValueError):
        DelayEstimator(dt, window_s=0.01, block_s=0.01, max_delay_s=0.05)


def test_forward_predictor_order_and_limits() -> None:
    dt, tau, w = 0.001, 0.006, 2 * math.pi * 3.0
    errors = {}
    for order in (1, 2):
        pred = ForwardPredictor(dt, order=order, max_delay_s=0.01, tau_rate=1.0,
                                accel_filter_s=0.0)
        worst = 0.0
        for n in range(2000):
            t = n * dt
            s_p, _ = pred.predict(math.sin(w * t), w * math.cos(w * t), tau)
            if n > 100:
                worst = max(worst, abs(s_p - math.sin(w * (t + tau))))
        errors[order] = worst
        assert pred.tau == pytest.approx(tau)
    # error of order p ~ (w tau)^(p+1)/(p+1)!: 0.0064 and 0.00036 for w tau = 0.113
    assert errors[1] < 0.0075 and errors[2] < 0.0015 and errors[2] < errors[1] / 4
    pred = ForwardPredictor(dt, order=1, max_delay_s=0.01, tau_rate=0.01)
    pred.predict(0.0, 0.0, 0.05)
    assert pred.tau == pytest.approx(1e-5)  # slewed at 0.01 s/s
    for _ in range(5000):
        pred.predict(0.0, 0.0, 0.05)
    assert pred.tau == 0.01  # clipped to max_delay_s
    pred.predict(0.0, 0.0, math.nan)
    assert pred.tau == 0.01  # nan holds
    with pytest.raises(ValueError):
        ForwardPredictor(dt, order=3)


# ---- actuator ----------------------------------------------------------------------------------

def test_expm2_matches_the_closed_form() -> None:
    # rotation generator: expm([[0, a], [-a, 0]]) = [[cos, sin], [-sin, cos]]
    a = 3.7
    r = _expm2(0.0, a, -a, 0.0)
    assert r == pytest.approx((math.cos(a), math.sin(a), -math.sin(a), math.cos(a)), abs=1e-12)


def test_second_order_actuator_step_response_is_exact() -> None:
    f_bw, zeta, dt = 80.0, 0.5, 0.001
    act = SecondOrderActuator(f_bw, zeta, x0=0.0)
    w = 2 * math.pi * f_bw
    wd = w * math.sqrt(1 - zeta ** 2)
    for n in range(1, 30):
        act.step(0.01, dt)
        t = n * dt
        envelope = math.exp(-zeta * w * t)
        exact = 0.01 * (1 - envelope * (math.cos(wd * t) + zeta * w / wd * math.sin(wd * t)))
        assert act.x == pytest.approx(exact, abs=1e-12)
    assert act.group_delay_s == pytest.approx(2 * zeta / w)


# ---- dampers -----------------------------------------------------------------------------------

def test_builtin_dampers_are_tension_positive() -> None:
    lin = LinearDamper(9500.0, temperature_coeff_per_k=-0.01)
    assert lin.force(0.0, 0.1) == pytest.approx(950.0)
    assert lin.force(0.0, -0.1) == pytest.approx(-950.0)
    assert lin.force(0.0, 0.1, temperature_c=40.0) == pytest.approx(950.0 * 0.8)
    bil = BilinearDamper(8000.0, 2000.0, 0.1, compression_ratio=0.5)
    assert bil.force(0.0, 0.1) == pytest.approx(800.0)
    assert bil.force(0.0, 0.2) == pytest.approx(1000.0)
    assert bil.force(0.0, -0.2) == pytest.approx(-500.0)
    assert damper_force(bil, 0.0, 0.0, 0.05, 20.0) == pytest.approx(400.0)


def test_damper_resolution_refusals() -> None:
    with pytest.raises(ParameterError, match='no builtin'):
        make_builtin_damper('magic', {})
    with pytest.raises(ParameterError, match='required'):
        make_builtin_damper('linear', {})
    with pytest.raises(ParameterError, match='unknown for builtin'):
        make_builtin_damper('linear', {'damping_n_s_m': 1.0, 'mass': 2.0})
    assert isinstance(resolve_damper('builtin', 'linear', {'damping_n_s_m': 10.0}), LinearDamper)


def test_project_damper_model_backend() -> None:
    """``backend: model`` builds the project model through make_damper(name, params, case)."""
    pytest.importorskip('yaml')
    try:
        import panto_ros.model.damper  # noqa: F401
    except ImportError as err:  # e.g. numpy missing on a minimal target
        with pytest.raises(BenchInitializationError):
            resolve_damper('model', 'linear', {})
        pytest.skip(f'project damper model not importable: {err}')
    damper = resolve_damper('model', 'linear', {}, overrides={'damper.C_lin': 1234.0})
    assert damper.force(0.0, 0.1, temperature_c=20.0) == pytest.approx(123.4)
    simplified = resolve_damper('auto', 'simplified', {}, case=2)
    assert simplified.force(0.0, 0.05, temperature_c=20.0) > 0.0  # extension: tension
    assert simplified.force(0.0, -0.05, temperature_c=20.0) < 0.0


# ---- loop pacing -------------------------------------------------------------------------------

def test_run_periodic_uses_absolute_deadlines_and_counts_overruns() -> None:
    now = [0.0]
    calls: list[float] = []

    def clock() -> float:
        return now[0]

    def sleep(s: float) -> None:
        now[0] += s

    def step(t: float) -> None:
        calls.append(t)
        now[0] += 0.0003 if len(calls) != 5 else 0.0104  # one 10 ms hiccup

    stats = run_periodic(step, 0.001, threading.Event(), duration_s=0.03, clock=clock,
                         sleep=sleep)
    assert stats.resyncs == 1 and stats.overruns >= 1
    assert calls[:4] == pytest.approx([0.0, 0.001, 0.002, 0.003])
    # after the re-anchor the period is 1 ms again, with no burst of catch-up cycles
    gaps = [b - a for a, b in zip(calls[6:], calls[7:])]
    assert gaps == pytest.approx([0.001] * len(gaps))


# ---- HIL graph wiring --------------------------------------------------------------------------

def test_hil_processes_and_parameter_split() -> None:
    import argparse

    from panto_ros.bench.bridge import BRIDGE_SCHEMA
    from panto_ros.bench.emulator import EMULATOR_SCHEMA
    from panto_ros.bench.launch import hil_processes, split_node_parameters

    real = hil_processes(argparse.Namespace(bench_interface='socketcan', bench_channel='can0',
                                            emulator_delay=0.0, compensation=True, case=2,
                                            params_file=''))
    assert real == [('damper_bridge_node', 'panto_ros.nodes.damper_bridge_node',
                     {'compensation.enabled': True, 'can.interface': 'socketcan',
                      'can.channel': 'can0'})]
    (name, _module, params), = hil_processes(argparse.Namespace(
        bench_interface='', bench_channel='', emulator_delay=0.003, compensation=False, case=3,
        params_file='my.yaml'))
    assert name == 'damper_bridge_node'
    bridge, emulator = split_node_parameters(params)
    assert emulator is not None and emulator['actuator.transport_delay_s'] == 0.003
    assert emulator['damper.case'] == 3 and emulator['damper.params_file'] == 'my.yaml'
    assert bridge['can.channel'] == emulator['can.channel']
    # both halves are valid parameter sets
    resolve(BRIDGE_SCHEMA, bridge, 'damper_bridge_node')
    resolve(EMULATOR_SCHEMA, emulator, 'bench_emulator')
    assert split_node_parameters({'a': 1, 'emulator.x': 2}) == ({'a': 1}, None)
    with pytest.raises(ValueError, match='channel'):
        hil_processes(argparse.Namespace(bench_interface='socketcan', bench_channel=''))


def test_panto_launch_hil_fault_injection_and_trace_options(tmp_path) -> None:
    """``panto launch hil --inject-* --can-trace``: parsed by the launcher, wired to the emulator."""
    import argparse

    from panto_ros import launcher
    from panto_ros.bench.emulator import EMULATOR_SCHEMA
    from panto_ros.bench.launch import DEFAULT_TRACE, hil_processes, split_node_parameters
    from panto_ros.errors import ParameterError

    parser = argparse.ArgumentParser()
    launcher.add_arguments(parser)
    args = parser.parse_args(['hil', '--inject-crc', '0.01', '--inject-rx-drop', '0.02',
                              '--inject-tx-drop', '0.03', '--inject-counter-jump', '0.04',
                              '--inject-stroke-freeze', '1.5', '--inject-valve-stuck', '0',
                              '--emulator-delay', '0.5'])
    (_n, _m, params), = hil_processes(args, str(tmp_path))
    bridge, emu = split_node_parameters(params)
    assert bridge['trace.path'] == str(tmp_path / DEFAULT_TRACE)
    assert emu is not None
    assert {k: v for k, v in emu.items() if k.startswith('inject.')} == {
        'inject.tx_crc_error_probability': 0.01, 'inject.rx_drop_probability': 0.02,
        'inject.tx_drop_probability': 0.03, 'inject.tx_counter_jump_probability': 0.04,
        'inject.stroke_freeze_after_s': 1.5, 'inject.valve_stuck_after_s': 0.0}
    assert emu['actuator.transport_delay_s'] == 0.5
    resolve(EMULATOR_SCHEMA, emu, 'bench_emulator')
    # no injection, no trace: nothing of it passed
    (_n, _m, params), = hil_processes(parser.parse_args(['hil', '--can-trace', '']), '')
    assert not [k for k in params if 'inject' in k or k == 'trace.path']
    with pytest.raises(ParameterError, match='needs the emulated bench'):
        hil_processes(parser.parse_args(['hil', '--bench-interface', 'socketcan',
                                         '--bench-channel', 'can0', '--inject-crc', '0.1']))
    with pytest.raises(ParameterError, match='--inject-crc = 0.9: must be a probability'):
        hil_processes(parser.parse_args(['hil', '--inject-crc', '0.9']))
    with pytest.raises(ParameterError, match='--emulator-delay'):
        hil_processes(parser.parse_args(['hil', '--emulator-delay', '2']))
