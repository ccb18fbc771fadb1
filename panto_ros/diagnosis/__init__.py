"""Diagnosis of measured data: one engine, one small module per level.

The steps, each in a module of its name:

1. :mod:`.signals` -- replay inputs: the measured signals a level's models are driven by
   (xdot from x where not measured, smoothed force, acceleration) and the train/held-out split;
2. :mod:`.noise` -- the measurement noise estimated from the data, and the noise floor of the
   residual it implies (sensor noise plus input noise propagated through the model);
3. :mod:`.forms` -- the baseline's *structure*: law families with free form parameters;
4. :mod:`.candidates` -- the candidate effects as composable terms of one predictor, with
   global starts where the objective has several minima (delay grid, compliance decades);
5. :mod:`.selection` -- forward selection: likelihood ratio / BIC on the effective sample
   size plus a practical-size rule against the *explainable* residual; ambiguous pairs;
6. :mod:`.verdict` -- what is left: residual per regime, velocity band, frequency band and its
   correlation with x, xdot, xddot against the noise floor; ``unexplained`` and where;
7. :mod:`.modelfile` -- the model file (loaded by ``make_damper``), reloaded and checked;
8. :mod:`.report` and :mod:`.figures` -- report.md and the PNGs.

:mod:`.engine` holds the run context every level shares; a level supplies its data, baseline,
candidates and regimes and calls the steps in order: :mod:`.damper` is the damper level,
:mod:`.pantograph` the pantograph level (which ``panto diagnose --level pantograph`` calls; it
reuses the replay, fitter, candidates and model file of
:mod:`panto_ros.analysis.diagnose_pantograph`, whose ``diagnose_pantograph`` delegates to it).
:mod:`.cli` is the ``panto diagnose`` command.
"""
