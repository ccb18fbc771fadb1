"""panto_ros: hardware-in-the-loop testing of a pantograph hydraulic damper.

Layers (imports point downwards only)::

    cli            `panto ...` sub-commands
    nodes          thin node programs (parameters in, topics out, core inside)
    middleware     pub/sub interface; rclpy and Cyclone DDS backends
    bench          damper bench: DBC codec, bridge logic, emulator
    analysis       metrics, spectra, figures, diagnosis
    sim            integrators, the coupled stepper, scenarios, runner
    model          the paper's Sect. 2 (kinematics, framework, head, catenary, dampers)
"""
__version__ = '0.1.0'
