"""The command line imports only the module of the sub-command it runs (issue 16)."""
from __future__ import annotations

import subprocess
import sys

import pytest

from panto_ros.cli import SUBCOMMANDS, build_parser, command_of

HEAVY = ('scipy.signal', 'scipy.optimize', 'matplotlib', 'cyclonedds', 'panto_ros.analysis.fitting', 'numba')
PROBE = ('import sys\nfrom panto_ros.cli import main\n'
         'try:\n    rc = main(sys.argv[1:])\nexcept SystemExit as e:\n    rc = e.code\n'
         f'print("HEAVY:" + ",".join(m for m in {HEAVY!r} if m in sys.modules), rc)')


def _heavy(argv):
    r = subprocess.run([sys.executable, '-c', PROBE] + argv, capture_output=True, text=True, check=True)
    line = [x for x in r.stdout.splitlines() if x.startswith('HEAVY:')][-1]
    mods, rc = line[6:].rsplit(' ', 1)
    return [m for m in mods.split(',') if m], int(rc)


@pytest.mark.parametrize('argv', [['--help'], ['run', 'operating', '--duration', '0.05'],
                                  ['run', '--help']])
def test_help_and_run_import_no_heavy_module(argv):
    heavy, rc = _heavy(argv)
    assert rc == 0 and heavy == []


def test_a_sub_command_still_gets_its_own_arguments(capsys):
    """The named sub-command is parsed with its module's arguments; the others are listed only."""
    args = build_parser(['sweep']).parse_args(['sweep', '--out', 'x', '-p', 'C0=1,2'])
    assert args.param == ['C0=1,2'] and args._main.__module__ == 'panto_ros.studies.sweep'
    for name, option in (('optimize', '--max-impact'), ('run', '--coupling'), ('sweep', '--no-batch')):
        with pytest.raises(SystemExit) as e:
            build_parser([name]).parse_args([name, '--help'])
        assert e.value.code == 0 and option in capsys.readouterr().out
    with pytest.raises(SystemExit):
        build_parser(['run']).parse_args(['sweep', '--out', 'x'])   # not declared for 'run'
    assert set(build_parser()._subparsers._group_actions[0].choices) == set(SUBCOMMANDS)


def test_command_of_finds_the_first_word():
    assert command_of(['-v', 'run', 'operating']) == 'run'
    assert command_of(['--help']) is None
    assert command_of([]) is None
