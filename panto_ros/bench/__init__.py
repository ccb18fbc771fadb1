"""The damper bench over CAN: protocol codec, host bridge, bench emulator.

Modules (pure Python + python-can + cantools; no numpy, no ROS)::

    codec      DBC (config/bench.dbc) encode/decode, CRC-8/SAE-J1850, alive counters, RxMonitor
    bridge     BenchBridge: host-side safety, watchdogs, soft start, delay measurement/compensation
    emulator   BenchEmulator: the bench on the same protocol (actuator, damper, sensors, watchdog)
    delay      cross-correlation delay estimator, forward predictor
    canio      can.Bus opening (ignore_config=True), notifier RX queue, absolute-deadline loop
    dampers    pure-Python damper stand-ins and the resolver for panto_ros.model.damper
    params     parameter schemas / validation (nested or dotted ROS parameters)
    launch     the bench processes of the HIL node graph (panto launch hil)
    testing    lock-step rig, sniffer and leaked-bus guard for tests

Submodules are not imported here, so ``import panto_ros.bench`` costs nothing.
"""
