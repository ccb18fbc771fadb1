"""Faults injected into the command line: each asserts the exit code, the message and what was kept.

No process is started here: every refusal must happen before anything runs, which the tests
see as "the output folder was not created" (the bag and the logs would be written into it).
Truth sources: files prepared here by hand (a file as --out, a binary damper file, a
parameter file with ``unit: g``), ``np.savetxt`` as a second CSV writer, the arrays' own
``nbytes``, and parameters.md's ranges for the default effect sizes.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from panto_ros.cli import main, write_series_csv


def _panto(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


BAD_RUN_ARGS = [
    (('--scenario', 'nowhere'), "unknown scenario 'nowhere'"),
    (('--case', '7'), 'unknown damper case 7'),
    (('--speed', '900'), 'speed 900.0 km/h outside 0..500'),
    (('--duration', '0'), '--duration 0.0 s: must be > 0'),
    (('--duration', '-1'), '--duration -1.0 s: must be > 0'),
    (('--damper', 'no_such_model.yaml'), "--damper 'no_such_model.yaml': no such file"),
    (('--damper', 'wobbly'), "unknown damper 'wobbly'"),
]


def _run_argv(opts: tuple[str, ...], out: Path) -> list[str]:
    """The same bad option for `panto run` (scenario positional)."""
    opts = list(opts)
    scenario = 'operating'
    if opts[0] == '--scenario':
        scenario, opts = opts[1], opts[2:]
    return ['run', scenario, *opts, '--out', str(out)]


@pytest.mark.parametrize('opts, message', BAD_RUN_ARGS)
def test_launch_and_run_refuse_the_same_bad_argument_before_anything_starts(capsys, tmp_path, opts,
                                                                            message):
    out = tmp_path / 'launch'
    code, _, err = _panto(capsys, 'launch', 'sim', *opts, '--out', str(out), '--no-progress')
    assert code == 2 and message in err, err
    assert not out.exists()                 # no process, no folder, no empty bag left behind
    out = tmp_path / 'run'
    code, _, err2 = _panto(capsys, *_run_argv(opts, out))
    assert code == 2 and message in err2, err2
    assert not out.exists()


def test_launch_with_a_finished_runs_folder_is_refused_and_the_bag_kept(capsys, tmp_path):
    out = tmp_path / 'run1'
    (out / 'bag').mkdir(parents=True)
    (out / 'bag' / 'bag.mcap').write_bytes(b'earlier run')
    code, _, err = _panto(capsys, 'launch', 'sim', '--duration', '1', '--out', str(out))
    assert code == 2 and 'is not empty' in err and '--overwrite' in err, err
    assert (out / 'bag' / 'bag.mcap').read_bytes() == b'earlier run'


# -- item 11: ordinary mistakes, no traceback ---------------------------------------------------
def test_out_that_is_a_file_or_cannot_be_created(capsys, tmp_path):
    f = tmp_path / 'a_file'
    f.write_text('keep me')
    for cmd in (['run', 'operating', '--duration', '0.1'], ['launch', 'sim', '--duration', '1'],
                ['damper-test'], ['synth', '--level', 'pantograph', '--effect', 'none']):
        code, _, err = _panto(capsys, *cmd, '--out', str(f))
        assert code == 2 and f"--out '{f}' is a file, not a folder" in err, (cmd, err)
        code, _, err = _panto(capsys, *cmd, '--out', str(f / 'sub'))
        assert code == 2 and 'cannot be created' in err and 'is a file, not a folder' in err, (cmd, err)
        assert 'Traceback' not in err
    assert f.read_text() == 'keep me'


@pytest.mark.parametrize('content, message', [
    (b'\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe\x00', 'not a text file'),
    (b'kind: [unclosed\n', 'not valid YAML'),
    (b'just: a mapping\n', 'expected kind: panto_ros/damper_model'),
])
def test_a_damper_file_that_is_not_a_model_is_named(capsys, tmp_path, content, message):
    path = tmp_path / 'model.yaml'
    path.write_bytes(content)
    for cmd in (['run', 'operating', '--duration', '0.1'], ['launch', 'sim', '--duration', '1']):
        code, _, err = _panto(capsys, *cmd, '--damper', str(path), '--out', str(tmp_path / 'o'))
        assert code == 2 and message in err and str(path) in err, err
    assert not (tmp_path / 'o').exists()


def test_a_missing_damper_file_and_a_folder_as_damper(capsys, tmp_path):
    code, _, err = _panto(capsys, 'run', 'operating', '--damper', str(tmp_path / 'gone' / 'model.yaml'))
    assert code == 2 and 'no such file' in err and 'unknown damper' not in err, err
    code, _, err = _panto(capsys, 'run', 'operating', '--damper', str(tmp_path))
    assert code == 2 and 'is a folder' in err, err


# -- item 12: one rule for every command that writes results ------------------------------------
WRITERS = [
    ['run', 'operating', '--duration', '0.1'],
    ['launch', 'sim', '--duration', '1'],
    ['reproduce', '--quick'],
    ['sweep', '-p', 'speed=150,200', '--duration', '0.1'],
    ['damper-test'],
    ['optimize', '--maxiter', '1'],
    ['diagnose', 'DATA'],
    ['synth', '--level', 'pantograph', '--effect', 'none'],
    ['synth', '--level', 'damper', '--effect', 'none'],
]


@pytest.mark.parametrize('cmd', WRITERS, ids=lambda c: ' '.join(c[:3]))
def test_every_writing_command_refuses_a_non_empty_out_folder(capsys, tmp_path, cmd):
    data = tmp_path / 'data.csv'
    data.write_text('t,x,force\n')
    cmd = [str(data) if c == 'DATA' else c for c in cmd]
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'earlier.txt').write_text('earlier results')
    code, _, err = _panto(capsys, *cmd, '--out', str(out))
    assert code == 2, err
    assert f"--out '{out}' is not empty (holds earlier.txt)" in err and '--overwrite' in err, err
    assert sorted(os.listdir(out)) == ['earlier.txt']
    assert (out / 'earlier.txt').read_text() == 'earlier results'


def test_overwrite_replaces_an_earlier_run_and_leaves_nothing_of_it(capsys, tmp_path):
    out = tmp_path / 'out'
    assert _panto(capsys, 'run', 'operating', '--duration', '0.2', '--out', str(out))[0] == 0
    (out / 'unrelated.txt').write_text('left over')
    code, _, _ = _panto(capsys, 'run', 'operating', '--duration', '0.3', '--out', str(out), '--overwrite')
    assert code == 0
    assert sorted(os.listdir(out)) == ['metrics.json', 'series.csv']
    assert json.loads((out / 'metrics.json').read_text())['duration'] == pytest.approx(0.3)


def test_overwrite_never_clears_the_current_folder(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'precious.txt').write_text('mine')
    code, _, err = _panto(capsys, 'run', 'operating', '--duration', '0.1', '--out', '.', '--overwrite')
    assert code == 2 and 'will not clear it' in err, err
    assert (tmp_path / 'precious.txt').read_text() == 'mine'


def test_sweep_resume_is_the_exception_and_a_finished_sweep_says_so(capsys, tmp_path):
    """Item 9: re-running a finished sweep reports 'all N cases already done' (exit 0)."""
    out = tmp_path / 'sweep'
    argv = ['sweep', '-p', 'speed=150,200', '--duration', '0.1', '--workers', '1', '--no-progress',
            '--out', str(out)]
    assert _panto(capsys, *argv)[0] == 0
    rows = (out / 'sweep.csv').read_text()
    code, stdout, err = _panto(capsys, *argv)
    assert code == 0, err
    assert 'all 2 cases already done' in stdout
    assert (out / 'sweep.csv').read_text() == rows


# -- item 10: synth's documented default size -----------------------------------------------------
def test_synth_pantograph_without_size_uses_a_typical_value(capsys, tmp_path):
    out = tmp_path / 'p1'
    code, stdout, err = _panto(capsys, 'synth', '--level', 'pantograph', '--effect', 'actuator_lag',
                               '--runs', 'short', '--seed', '1', '--out', str(out))
    assert code == 0, err
    truth = yaml.safe_load((out / 'truth.yaml').read_text())['params']
    assert 0.5 <= truth['actuator.tau'] <= 2.0           # parameters.md §5: lag 0.5-2 s
    assert 0.2 <= truth['actuator.dead_time'] <= 0.6     # and 0.2-0.6 s dead time
    assert (out / 'runs.yaml').exists()


# -- item 13: memory of a long embedded run -----------------------------------------------------------
def test_a_run_that_does_not_fit_in_memory_is_refused_with_the_estimate(capsys, tmp_path):
    out = tmp_path / 'long'
    code, _, err = _panto(capsys, 'run', 'operating', '--duration', '1e7', '--out', str(out))
    assert code == 2, err
    assert '1e+10 steps' in err and 'TB of memory' in err and 'available' in err, err
    assert not out.exists()


def test_the_memory_estimate_bounds_what_a_run_holds():
    from panto_ros.model.params import load_params
    from panto_ros.runargs import check_memory
    from panto_ros.sim.runner import run
    from panto_ros.sim.scenarios import build
    res = run(build('operating', load_params(), duration=0.5))
    buffers = {}
    for a in res.series.values():
        base = a if a.base is None else a.base
        buffers[id(base)] = base.nbytes
    held = sum(buffers.values())
    estimate = check_memory(0.5, 1e-3, available=10 ** 12)
    assert held <= estimate <= 1.2 * held
    with pytest.raises(Exception, match='at most about'):
        check_memory(0.5, 1e-3, available=estimate)


def test_series_csv_equals_savetxt(tmp_path):
    rng = np.random.default_rng(0)
    series = {n: rng.normal(scale=10.0 ** rng.integers(-6, 6), size=5000) for n in ('t', 'a', 'b')}
    write_series_csv(str(tmp_path / 'mine.csv'), series)
    np.savetxt(tmp_path / 'ref.csv', np.column_stack(list(series.values())), delimiter=',',
               header='t,a,b', comments='', fmt='%.12g')
    assert (tmp_path / 'mine.csv').read_text() == (tmp_path / 'ref.csv').read_text()


# -- item 14: units of a parameter file ---------------------------------------------------------------
def _params_with(tmp_path: Path, group: str, key: str, unit: str, value: float | None = None) -> Path:
    from panto_ros.model.params import find_config
    raw = yaml.safe_load(Path(find_config('pantograph.yaml')).read_text())
    leaf = raw[group][key]
    leaf['unit'] = unit
    if value is not None:
        leaf['value'] = value
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump(raw))
    return path


def test_a_mass_in_grams_is_refused_naming_key_and_units(capsys, tmp_path):
    path = _params_with(tmp_path, 'masses', 'm3', 'g', 12000.0)
    code, _, err = _panto(capsys, 'run', 'operating', '--params', str(path), '--out', str(tmp_path / 'o'))
    assert code == 2, err
    assert 'masses.m3' in err and "unit 'g' given" in err and "expects 'kg'" in err, err
    assert not (tmp_path / 'o').exists()


def test_unit_spellings_and_an_angle_in_radians(tmp_path):
    from panto_ros.errors import ParameterError
    from panto_ros.model.params import load_params
    load_params(_params_with(tmp_path, 'head', 'c_h', 'N*s/m'))          # same unit, other spelling
    load_params(_params_with(tmp_path, 'catenary', 'a1', '-'))             # dimensionless
    with pytest.raises(ParameterError, match=r"geometry\.beta.*'rad' given.*'deg'"):
        load_params(_params_with(tmp_path, 'geometry', 'beta', 'rad', 2.413))
    with pytest.raises(ParameterError, match=r"actuator\.tau.*'ms' given.*'s'"):
        load_params(_params_with(tmp_path, 'actuator', 'tau', 'ms'))


def test_overwrite_never_clears_a_folder_holding_an_input(capsys, tmp_path):
    """`panto diagnose DIR --out DIR --overwrite` must not delete the measured data."""
    data = tmp_path / 'd1'
    code, _, err = _panto(capsys, 'synth', '--level', 'damper', '--effect', 'none', '--duration', '2',
                          '--out', str(data))
    assert code == 0, err
    before = sorted(os.listdir(data))
    code, _, err = _panto(capsys, 'diagnose', str(data / 'damper.csv'), '--out', str(data), '--overwrite')
    assert code == 2 and 'holds the input' in err, err
    assert sorted(os.listdir(data)) == before
    # a scenario *name* that happens to be the output folder's name is not an input
    monkey = tmp_path / 'operating'
    monkey.mkdir()
    (monkey / 'old.txt').write_text('x')
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        code, _, err = _panto(capsys, 'run', 'operating', '--duration', '0.1', '--out', 'operating',
                              '--overwrite')
    finally:
        os.chdir(cwd)
    assert code == 0, err
    assert sorted(os.listdir(monkey)) == ['metrics.json', 'series.csv']
