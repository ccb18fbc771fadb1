"""Step 7: the model file of a diagnosis, written, loaded back and compared.

``model.yaml`` (``kind: panto_ros/damper_model``) carries the refitted baseline (``overrides``)
and every chosen effect in model-file order; :func:`panto_ros.model.damper.make_damper` loads
it, so ``panto run --damper``, damper_node and sim_node use it.  When the baseline *form*
differs from the parameter file's law, the file also carries ``baseline_form`` (family,
transition velocity, extension exponent): the project's damper models cannot yet simulate
another form, so the loaded model then differs from the diagnosed one -- ``form_in_simulator``
is false and the deviation says by how much.
"""
from __future__ import annotations

import math
import os
from typing import Any, Mapping

import numpy as np


def write_and_check(out: str, spec: Mapping[str, Any], params: Any, sig: Any, F_model: np.ndarray,
                    result: Mapping[str, Any], floor_rms: float) -> dict[str, Any]:
    """Write ``out/model.yaml``, reload it through make_damper, replay the record, compare."""
    from panto_ros.model.damper import make_damper
    from panto_ros.model.damper_effects import replay, write_model_file
    path = os.path.join(out, 'model.yaml')
    comment = (f'written by panto diagnose --level damper: causes {", ".join(result["causes"]) or "none"}\n'
               f'overrides: calibrated to the record {result["data"]["source"]} (baseline refit)\n'
               f'load with: panto run SCENARIO --damper {path}')
    write_model_file(path, spec, comment=comment)
    model = make_damper(path, params)
    F_back = replay(model, sig.t, sig.x, sig.v, sig.T)
    d = F_back - F_model
    dev = float(np.max(np.abs(d)))
    rms = float(np.sqrt(np.mean(d ** 2)))
    exact = dev <= 1e-6 * max(1.0, float(np.max(np.abs(F_model))))
    form_ok = 'baseline_form' not in spec
    # the equation-error predictor of series_compliance differs from the simulated spring
    # by a fraction of the noise; anything larger is a real difference
    ok = form_ok and (exact or rms <= 0.5 * floor_rms)
    return {'path': path, 'reloaded_by': 'panto_ros.model.damper.make_damper',
            'max_deviation_N': dev, 'rms_deviation_N': rms, 'ok': bool(ok),
            'form_in_simulator': form_ok,
            'note': ('' if form_ok else 'baseline_form differs from the parameter file law; the '
                     'simulator uses the nearest law it has (same C0, F_const, bcd_level)')
            if math.isfinite(rms) else 'replay not finite',
            'describe': model.describe()}
