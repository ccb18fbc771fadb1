"""Studies that use the simulator and the analysis: sweeps, optimisation, the paper's
reproduction and the damper test (the layer above ``sim/`` and ``analysis/``)."""
