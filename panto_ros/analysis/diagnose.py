"""``panto diagnose`` (kept for its import path): the engine lives in :mod:`panto_ros.diagnosis`.

The damper level is :func:`panto_ros.diagnosis.damper.diagnose_damper`, the CLI
:mod:`panto_ros.diagnosis.cli`; the pantograph level is
:mod:`panto_ros.analysis.diagnose_pantograph`.
"""
from __future__ import annotations

from panto_ros.diagnosis.cli import add_arguments, main
from panto_ros.diagnosis.damper import diagnose_damper
from panto_ros.diagnosis.signals import REGIMES, SG_WINDOW_S, prepare_signals, regime_masks

__all__ = ['diagnose_damper', 'prepare_signals', 'regime_masks', 'SG_WINDOW_S', 'add_arguments',
           'main', 'REGIMES']
