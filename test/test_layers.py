"""Imports point downwards only: ``model/`` and ``sim/`` import nothing above them (issue 16).

Every import statement of every module of the two packages (at module level and inside
functions) is read with :mod:`ast` and resolved to an absolute module name; the test fails if
one names a panto_ros package above the layer, or a third-party module other than numpy, scipy,
PyYAML (and numba, the optional compiled path of ``sim/``).
"""
from __future__ import annotations

import ast
import os
import sys

import pytest

ROOT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'panto_ros')

ALLOWED = {
    # layer: panto_ros modules it may import (prefixes), third-party top-level modules
    'model': (('panto_ros.model', 'panto_ros.errors'), {'numpy', 'scipy', 'yaml'}),
    'sim': (('panto_ros.model', 'panto_ros.sim', 'panto_ros.errors'), {'numpy', 'scipy', 'yaml', 'numba'}),
}
STDLIB = set(sys.stdlib_module_names) | {'__future__'}
EXCEPTIONS = {
    # (module, imported name): why it may
    ('panto_ros.model.params', 'ament_index_python.packages'):
        'find_config: the config folder of a colcon install (optional, inside try/except)',
}


def imported_modules(source: str, module: str) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in ``source`` of the module ``module``
    (dotted; a package's ``__init__`` is named by the package)."""
    out = []
    package = module.rsplit('.', 1)[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - node.level + 1]
                name = '.'.join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            if node.module is None or name in ('panto_ros', 'panto_ros.sim', 'panto_ros.model'):
                # ``from panto_ros import analysis``: each imported name is a module
                out.extend((node.lineno, f'{name}.{a.name}') for a in node.names)
            else:
                out.append((node.lineno, name))
    return out


def violations(source: str, module: str, layer: str) -> list[str]:
    """The imports of ``source`` that the layer may not make, as 'module:line name'."""
    own, third = ALLOWED[layer]
    bad = []
    for line, name in imported_modules(source, module):
        if (module, name) in EXCEPTIONS:
            continue
        top = name.split('.')[0]
        if top == 'panto_ros':
            if not any(name == p or name.startswith(p + '.') for p in own):
                bad.append(f'{module}:{line} {name}')
        elif top not in STDLIB and top not in third:
            bad.append(f'{module}:{line} {name}')
    return bad


def _modules(layer: str):
    folder = os.path.join(ROOT, layer)
    for f in sorted(os.listdir(folder)):
        if f.endswith('.py'):
            name = f'panto_ros.{layer}.' + ('__init__' if f == '__init__.py' else f[:-3])
            with open(os.path.join(folder, f), encoding='utf-8') as fh:
                yield name, fh.read()


@pytest.mark.parametrize('layer', sorted(ALLOWED))
def test_layer_imports_nothing_above_it(layer):
    mods = list(_modules(layer))
    assert len(mods) >= 5                       # the folder was found and read
    bad = [v for name, src in mods for v in violations(src, name, layer)]
    assert bad == []


@pytest.mark.parametrize('src, layer, expected', [
    ('from panto_ros.analysis.metrics import run_metrics', 'sim', 1),
    ('def f():\n    from panto_ros.studies import sweep\n', 'sim', 1),
    ('from ..analysis import metrics', 'sim', 1),
    ('from panto_ros import nodes', 'sim', 1),
    ('import rclpy', 'model', 1),
    ('import matplotlib.pyplot as plt', 'sim', 1),
    ('from panto_ros.sim import stepper', 'model', 1),
    ('from . import stepper\nfrom panto_ros.model.damper import make_damper\nimport numpy, math',
     'sim', 0),
    ('from panto_ros.errors import ModelError\nimport scipy.integrate', 'model', 0),
])
def test_the_checker_finds_an_upward_import(src, layer, expected):
    """The check itself: an upward import (absolute, relative, inside a function) is found."""
    assert len(violations(src, f'panto_ros.{layer}.x', layer)) == expected
