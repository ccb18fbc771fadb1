"""ROS-style parameters: params files, /** wildcards, -p values, types and unknown names.

Pure parsing: no DDS participant is created (``resolve_parameters`` runs before any backend).
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from panto_ros.errors import ParameterError
from panto_ros.middleware import params
from panto_ros.middleware.base import create_node

DECLARED = {
    'rate_hz': 1000.0,
    'case': 2,
    'enabled': True,
    'scenario': 'operating',
    'gains': [1.0, 2.0],
    'names': ['s', 'x'],
    'damper.c0': 9500.0,
    'damper.f_const': 480.0,
}


def resolve(args: list[str], declared: dict | None = None, name: str = 'sim_node') -> dict:
    return params.resolve_parameters(declared or DECLARED, params.parse_ros_args(args, name))


def write(tmp_path: Path, text: str, name: str = 'params.yaml') -> str:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return str(path)


def test_defaults_apply_without_arguments() -> None:
    values = resolve([])
    assert values['rate_hz'] == 1000.0 and values['case'] == 2
    assert values['use_sim_time'] is False


def test_params_file_section_of_this_node_overrides_defaults(tmp_path: Path) -> None:
    path = write(tmp_path, """
        sim_node:
          ros__parameters:
            rate_hz: 500.0
            case: 3
            names: [a, b, c]
        """)
    values = resolve(['--ros-args', '--params-file', path])
    assert values['rate_hz'] == 500.0 and values['case'] == 3
    assert values['names'] == ['a', 'b', 'c']


def test_wildcard_section_applies_to_every_node(tmp_path: Path) -> None:
    path = write(tmp_path, """
        /**:
          ros__parameters:
            use_sim_time: true
            other_nodes_parameter: 1
        """)
    values = resolve(['--ros-args', '--params-file', path])
    assert values['use_sim_time'] is True


def test_node_specific_value_beats_wildcard_even_when_earlier(tmp_path: Path) -> None:
    path = write(tmp_path, """
        sim_node:
          ros__parameters:
            case: 1
        /**:
          ros__parameters:
            case: 3
        """)
    assert resolve(['--ros-args', '--params-file', path])['case'] == 1


def test_later_file_wins_within_the_same_precedence(tmp_path: Path) -> None:
    first = write(tmp_path, "sim_node:\n  ros__parameters:\n    case: 1\n", 'a.yaml')
    second = write(tmp_path, "/sim_node:\n  ros__parameters:\n    case: 3\n", 'b.yaml')
    assert resolve(['--ros-args', '--params-file', first, '--params-file', second])['case'] == 3


def test_nested_dicts_flatten_to_dotted_names(tmp_path: Path) -> None:
    path = write(tmp_path, """
        sim_node:
          ros__parameters:
            damper:
              c0: 15570.0
              f_const: 927.7
        """)
    values = resolve(['--ros-args', '--params-file', path])
    assert values['damper.c0'] == 15570.0 and values['damper.f_const'] == 927.7


def test_dash_p_values_are_parsed_as_yaml() -> None:
    values = resolve(['--ros-args', '-p', 'rate_hz:=2.5e2', '-p', 'case:=4', '-p',
                      'enabled:=false', '-p', 'scenario:=raising', '-p', 'gains:=[3.0, 4.5]'])
    assert values['rate_hz'] == 250.0 and values['case'] == 4 and values['enabled'] is False
    assert values['scenario'] == 'raising' and values['gains'] == [3.0, 4.5]


def test_exponent_without_dot_is_a_float_like_rcl() -> None:
    assert params.parse_param_value('1e3') == 1000.0
    assert params.parse_param_value('-2E-4') == -2e-4
    assert params.parse_param_value('1000') == 1000


def test_wrong_type_in_params_file_raises_naming_the_parameter(tmp_path: Path) -> None:
    path = write(tmp_path, "sim_node:\n  ros__parameters:\n    scenario: 3\n")
    with pytest.raises(ParameterError, match='scenario') as info:
        resolve(['--ros-args', '--params-file', path])
    assert info.value.key == 'scenario'
    assert 'expected string' in str(info.value)


def test_integer_for_a_float_parameter_is_rejected_like_rclpy() -> None:
    with pytest.raises(ParameterError, match='rate_hz') as info:
        resolve(['--ros-args', '-p', 'rate_hz:=1000'])
    assert 'expected double, got integer' in str(info.value)


def test_mixed_list_is_rejected() -> None:
    with pytest.raises(ParameterError, match='gains'):
        resolve(['--ros-args', '-p', 'gains:=[1, 2.0]'])


def test_unknown_key_in_this_nodes_section_raises_naming_it(tmp_path: Path) -> None:
    path = write(tmp_path, "sim_node:\n  ros__parameters:\n    rate_hz: 1.0\n    rate_khz: 1.0\n")
    with pytest.raises(ParameterError, match='rate_khz') as info:
        resolve(['--ros-args', '--params-file', path])
    assert info.value.key == 'rate_khz'


def test_unknown_nested_key_is_named_with_its_dotted_path(tmp_path: Path) -> None:
    path = write(tmp_path, "sim_node:\n  ros__parameters:\n    damper:\n      c1: 1.0\n")
    with pytest.raises(ParameterError) as info:
        resolve(['--ros-args', '--params-file', path])
    assert info.value.key == 'damper.c1'


def test_sections_of_other_nodes_are_ignored(tmp_path: Path) -> None:
    path = write(tmp_path, "damper_node:\n  ros__parameters:\n    unknown_here: 1\n")
    assert resolve(['--ros-args', '--params-file', path])['case'] == 2


def test_unknown_dash_p_parameter_raises_naming_it() -> None:
    with pytest.raises(ParameterError, match='cas\\b'):
        resolve(['--ros-args', '-p', 'cas:=3'])


def test_node_rename_selects_the_params_section_of_the_new_name(tmp_path: Path) -> None:
    path = write(tmp_path, "sim2:\n  ros__parameters:\n    case: 1\n")
    ros_args = params.parse_ros_args(['--ros-args', '-r', '__node:=sim2', '--params-file', path],
                                     'sim_node')
    assert ros_args.node_name == 'sim2'
    assert params.resolve_parameters(DECLARED, ros_args)['case'] == 1


def test_namespace_remap_changes_the_fully_qualified_name(tmp_path: Path) -> None:
    path = write(tmp_path, "/hil/sim_node:\n  ros__parameters:\n    case: 3\n")
    ros_args = params.parse_ros_args(['--ros-args', '-r', '__ns:=/hil', '--params-file', path],
                                     'sim_node')
    assert ros_args.fully_qualified_name == '/hil/sim_node'
    assert params.resolve_parameters(DECLARED, ros_args)['case'] == 3


def test_non_ros_arguments_are_kept_in_order() -> None:
    ros_args = params.parse_ros_args(['--verbose', '--ros-args', '-p', 'case:=1', '--', 'x'],
                                     'sim_node')
    assert ros_args.unparsed == ['--verbose', 'x']


def test_unknown_ros_argument_is_refused() -> None:
    with pytest.raises(ParameterError, match='--bogus'):
        params.parse_ros_args(['--ros-args', '--bogus'], 'sim_node')


def test_missing_params_file_is_a_parameter_error(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match='cannot read'):
        resolve(['--ros-args', '--params-file', str(tmp_path / 'missing.yaml')])


def test_malformed_params_layout_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path, "sim_node:\n  rate_hz: 1.0\n")
    with pytest.raises(ParameterError, match='ros__parameters'):
        resolve(['--ros-args', '--params-file', path])


def test_empty_list_default_is_a_programming_error() -> None:
    with pytest.raises(ValueError, match='empty list'):
        params.resolve_parameters({'topics': []}, params.parse_ros_args([], 'n'))


def test_create_node_raises_parameter_error_before_any_backend_starts() -> None:
    with pytest.raises(ParameterError, match='rate_hz'):
        create_node('sim_node', args=['--ros-args', '-p', 'rate_hz:=fast'],
                    parameters={'rate_hz': 1000.0}, backend='no-backend-reached')


def test_node_program_turns_parameter_error_into_exit_code_2_and_one_line(tmp_path: Path) -> None:
    path = write(tmp_path, "recorder_node:\n  ros__parameters:\n    bag_pth: /tmp/x\n")
    result = subprocess.run(
        [sys.executable, '-m', 'panto_ros.nodes.recorder_node', '--ros-args', '--params-file',
         path], capture_output=True, text=True, timeout=30,
        env={'PYTHONPATH': str(Path(__file__).resolve().parents[1]), 'PANTO_BACKEND': 'dds',
             'PATH': '/usr/bin:/bin'})
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and 'bag_pth' in lines[0], result.stderr
