"""`panto launch`: which processes it starts and with which parameters (no process is started)."""
from __future__ import annotations

import argparse

import pytest

from panto_ros import launcher


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    launcher.add_arguments(p)
    return p.parse_args(list(argv))


def _params(proc: launcher.Proc) -> dict[str, str]:
    argv = proc.argv
    return dict(argv[i + 1].split(':=', 1) for i, a in enumerate(argv) if a == '-p')


def test_sim_graph_is_recorder_catenary_damper_then_sim_node(tmp_path) -> None:
    procs = launcher.build_graph(_args('sim', '--duration', '2'), str(tmp_path))
    assert [p.name for p in procs] == ['recorder_node', 'catenary_node', 'damper_node', 'sim_node']
    sim = _params(procs[-1])
    assert sim['duration'] == '2.0' and sim['mode'] == 'lockstep'
    assert 'realtime_timeout_s' not in sim          # sim_node's own default (20 ms) applies
    assert _params(procs[0])['bag_path'] == str(tmp_path / 'bag')


@pytest.mark.parametrize('graph, expected', [('sim', '0.5'), ('hil', '0.5')])
def test_realtime_timeout_option_reaches_sim_node(tmp_path, graph: str, expected: str) -> None:
    procs = launcher.build_graph(_args(graph, '--mode', 'realtime', '--realtime-timeout', '0.5'),
                                 str(tmp_path))
    assert _params(procs[-1])['realtime_timeout_s'] == expected


def test_emulated_hil_gets_the_relaxed_watchdogs_and_sim_timeout(tmp_path) -> None:
    procs = launcher.build_graph(_args('hil', '--mode', 'realtime'), str(tmp_path))
    sim = _params(procs[-1])
    assert float(sim['realtime_timeout_s']) == launcher.SIM_REALTIME_TIMEOUT_HIL_S
    bridge = next(p for p in procs if p.name == 'damper_bridge_node')
    bp = _params(bridge)
    for key, value in launcher.EMULATED_HIL_WATCHDOGS.items():
        assert float(bp[key]) == value


@pytest.mark.parametrize('bench', [(), ('--bench-interface', 'socketcan', '--bench-channel', 'can0')])
def test_watchdog_s_sets_every_time_watchdog_of_the_bench(tmp_path, bench) -> None:
    """``--watchdog-s`` is hil.launch.py's ``watchdog_s:=``: over the emulated bench's slack and
    over config/bench.yaml's values for a real bench."""
    procs = launcher.build_graph(_args('hil', '--mode', 'realtime', '--watchdog-s', '0.4', *bench),
                                 str(tmp_path))
    bp = _params(next(p for p in procs if p.name == 'damper_bridge_node'))
    assert {k: float(bp[k]) for k in launcher.BENCH_WATCHDOG_KEYS} == \
        dict.fromkeys(launcher.BENCH_WATCHDOG_KEYS, 0.4)


@pytest.mark.parametrize('argv', [('hil', '--watchdog-s', '0'), ('hil', '--watchdog-s', '1.5'),
                                  ('hil', '--watchdog-s', 'nan'), ('sim', '--watchdog-s', '0.5')])
def test_bad_watchdog_s_is_refused_naming_it(tmp_path, argv) -> None:
    with pytest.raises(launcher.ParameterError, match='--watchdog-s'):
        launcher.build_graph(_args(*argv), str(tmp_path))


def _env(procs: list[launcher.Proc]) -> dict[str, dict[str, str]]:
    return {p.name: p.env for p in procs}


def test_without_realtime_options_no_process_gets_scheduling_overrides(tmp_path) -> None:
    procs = launcher.build_graph(_args('sim', '--mode', 'realtime'), str(tmp_path))
    assert all(p.env == {} for p in procs)


def test_rt_priority_ranks_sim_over_damper_and_leaves_unawaited_nodes_normal(tmp_path) -> None:
    env = _env(launcher.build_graph(_args('sim', '--mode', 'realtime', '--rt-priority', '30',
                                          '--cpus', '0'), str(tmp_path)))
    prio = {name: int(e['PANTO_RT_PRIORITY']) for name, e in env.items()}
    assert prio['sim_node'] == 30 and prio['damper_node'] == 20
    assert prio['catenary_node'] == 0 and prio['recorder_node'] == 0
    assert {e['PANTO_CPUS'] for e in env.values()} == {'0'}


def test_hil_bridge_is_ranked_like_the_virtual_damper(tmp_path) -> None:
    env = _env(launcher.build_graph(_args('hil', '--mode', 'realtime', '--rt-priority', '5'),
                                    str(tmp_path)))
    assert env['damper_bridge_node']['PANTO_RT_PRIORITY'] == '1'     # P - 10, at least 1
    assert env['sim_node']['PANTO_RT_PRIORITY'] == '5'


def test_split_placement_puts_the_loop_on_its_own_cpus_and_the_peers_on_the_others(tmp_path) -> None:
    env = _env(launcher.build_graph(_args('sim', '--mode', 'realtime', '--rt-priority', '30',
                                          '--cpus', '0/1'), str(tmp_path)))
    assert env['sim_node']['PANTO_CPUS'] == '0'
    assert {env[n]['PANTO_CPUS'] for n in ('catenary_node', 'damper_node', 'recorder_node')} == {'1'}
    assert env['sim_node']['PANTO_RT_PRIORITY'] == '30' and env['damper_node']['PANTO_RT_PRIORITY'] == '20'


def test_split_placement_counts_every_cpu_it_uses_for_the_hil_loops(tmp_path) -> None:
    procs = launcher.build_graph(_args('hil', '--cpus', '0/1-2', '--rt-priority', '30'), str(tmp_path))
    assert {p.name: p.env['PANTO_CPUS'] for p in procs}['sim_node'] == '0'
    assert launcher.all_cpus('0/1-2') == '0,1,2'


def test_viewer_joins_the_peers_when_a_split_placement_uses_every_cpu(monkeypatch) -> None:
    monkeypatch.setattr('os.sched_getaffinity', lambda pid: {0, 1})     # a 2-CPU machine
    assert launcher.view_cpus('0') == '1'          # a CPU the nodes do not use
    assert launcher.view_cpus('0/1') == '1'        # none free: the peers' CPU, never the loop's
    assert launcher.view_cpus('0-1') == ''         # every CPU shared by the nodes: unpinned


@pytest.mark.parametrize('option, value', [('--cpus', '0-'), ('--cpus', '1-0'), ('--rt-priority', '100'),
                                           ('--cpus', '0/'), ('--cpus', '0/1/2'), ('--cpus', '0/x')])
def test_bad_realtime_option_is_refused_naming_it(tmp_path, option: str, value: str) -> None:
    with pytest.raises(launcher.ParameterError, match=option.lstrip('-').replace('-', '_')):
        launcher.build_graph(_args('sim', option, value), str(tmp_path))


@pytest.mark.parametrize('argv', [('hil', '--cpus', '0'), ('hil', '--cpus', '0', '--bench-interface', 'socketcan',
                                                            '--bench-channel', 'can0')])
def test_hil_graph_is_not_pinned_to_fewer_cpus_than_its_1khz_loops(tmp_path, argv) -> None:
    with pytest.raises(launcher.ParameterError, match='1 kHz loops'):
        launcher.build_graph(_args(*argv), str(tmp_path))


def test_hil_graph_may_be_pinned_to_one_cpu_per_loop(tmp_path) -> None:
    procs = launcher.build_graph(_args('hil', '--cpus', '0-2', '--rt-priority', '30'), str(tmp_path))
    assert all(p.env['PANTO_CPUS'] == '0-2' for p in procs)


def test_bench_lockstep_steps_the_emulated_bench_per_request(tmp_path) -> None:
    procs = launcher.build_graph(_args('hil', '--bench-lockstep'), str(tmp_path))
    bridge = _params(next(p for p in procs if p.name == 'damper_bridge_node'))
    sim = _params(procs[-1])
    assert bridge['lockstep'] == 'true' and bridge['emulator.enabled'] == 'true'
    assert float(bridge['target_timeout_s']) == launcher.LOCKSTEP_BENCH_TARGET_TIMEOUT_S
    assert sim['mode'] == 'lockstep'
    assert float(sim['start_timeout_s']) == launcher.LOCKSTEP_BENCH_START_TIMEOUT_S
    # below sim_node's own lockstep watchdog of the HIL graph: the bench stops first
    assert launcher.LOCKSTEP_BENCH_TARGET_TIMEOUT_S < float(sim['lockstep_timeout_s'])
    plain = launcher.build_graph(_args('hil'), str(tmp_path))
    assert 'lockstep' not in _params(next(p for p in plain if p.name == 'damper_bridge_node'))
    assert 'start_timeout_s' not in _params(plain[-1])


@pytest.mark.parametrize('argv, why', [
    (('--mode', 'realtime'), 'needs --mode lockstep'),
    (('--bench-interface', 'socketcan', '--bench-channel', 'can0'), 'real bench keeps wall time')])
def test_bench_lockstep_is_refused_in_realtime_and_on_a_real_bench(tmp_path, argv, why) -> None:
    from panto_ros.errors import ParameterError
    with pytest.raises(ParameterError, match=f'--bench-lockstep.*{why}'):
        launcher.build_graph(_args('hil', '--bench-lockstep', *argv), str(tmp_path))


@pytest.mark.parametrize('metadata', [None, 'rosbag2_bagfile_information:\n  custom_data: {}\n',
                                      ': not yaml: [', "rosbag2_bagfile_information:\n  custom_data:\n"
                                      "    panto_ros.lost_steps: '0'\n"])
def test_a_bag_without_counted_losses_gets_no_loss_warning(tmp_path, metadata) -> None:
    if metadata is not None:
        (tmp_path / 'metadata.yaml').write_text(metadata)
    assert launcher.recorded_losses(str(tmp_path)) is None

