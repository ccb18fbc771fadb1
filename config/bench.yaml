# Damper bench: host bridge and bench emulator parameters (ROS 2 parameter file).
# SI units throughout.  Use: ros2 run panto_ros damper_bridge_node --ros-args --params-file bench.yaml
# Every key is optional (defaults in panto_ros/bench/bridge.py BRIDGE_SCHEMA and
# panto_ros/bench/emulator.py EMULATOR_SCHEMA); unknown keys are refused.
# Protocol: config/bench.dbc, documented in docs/bench.md.

damper_bridge_node:
  ros__parameters:
    can:
      interface: virtual          # python-can interface: socketcan, pcan, kvaser, vector, virtual, ...
      channel: panto_bench        # e.g. can0 / vcan0 for socketcan
      bitrate: 1000000            # bit/s; must match the bench (socketcan: set with `ip link`)
      receive_own_messages: false
      tx_timeout_s: 0.0           # 0: never block the 1 kHz loop on a full TX queue
    dbc_path: ""                  # "" = installed config/bench.dbc
    cycle_period_s: 0.001         # nominal control period
    limits:
      stroke_m: 0.065             # |commanded stroke| clamp (end stops of the bench at 0.070)
      velocity_m_s: 1.5           # |commanded velocity| clamp and stroke slew limit
      acceleration_m_s2: 200.0    # rate limit on the velocity command
      force_n: 18000.0            # |measured force| that latches FORCE_LIMIT (safe stop)
      input_stroke_reject_m: 0.1  # |target stroke| beyond this is invalid input (safe stop)
      input_velocity_reject_m_s: 5.0
    watchdog:
      feedback_timeout_s: 0.010   # no valid BENCH_FB1 for this long while moving: safe stop
      heartbeat_timeout_s: 0.5    # no BENCH_HEARTBEAT for this long while moving: safe stop
      cycle_overrun_s: 0.010      # gap between two update() calls while moving: safe stop
      bench_activation_timeout_s: 0.05
      max_counter_delta: 3        # accept alive-counter increments 1..3
      max_tx_errors: 10           # consecutive failed sends: safe stop
    soft_start:
      duration_s: 2.0             # blend from the measured stroke into the target
    timing:
      heartbeat_period_s: 0.1
      bus_state_poll_s: 0.1
    estop:
      burst_frames: 3
    delay:
      enabled: true
      window_s: 1.0
      block_s: 0.1
      max_delay_s: 0.03
      min_excitation_m: 0.0002
      min_correlation: 0.9
      range_s: 0.25               # lag range of the decimated (coarse) stage: 80 ms is measured
      range_decimation: 5         # coarse stage step: 5 cycles (5 ms), parabola-refined
      limit_s: 0.05               # measured loop delay above this: DELAY_LIMIT (safe stop)
      unmeasured_windows: 5       # excited windows in a row without an estimate: DELAY_UNMEASURED
    plausibility:                 # host-side checks of the bench's own measurements
      enabled: true
      following_tolerance_m: 0.005  # measured stroke vs the commands within the measured delay
      following_time_s: 0.05        # ... outside for this long: STROKE_NOT_FOLLOWING
      frozen_frames: 50             # bit-identical stroke / force in this many BENCH_FB1 frames
      frozen_min_motion_m: 0.0005   # ... while the command moved this much: STROKE/FORCE_FROZEN
    pairing:                      # damper_bridge_node: command only from one kinematics writer
      enabled: true
      writer_id: ""               # "" = the first matched writer; else its id (GUID, status key
                                  # pairing.writer)
    trace:
      path: ""                    # candump-style trace of every frame: .log (candump), .asc,
                                  # .blf, .csv, .trc by extension; "" = none
    compensation:
      enabled: false              # forward prediction over the measured delay (see docs/bench.md)
      source: measured            # measured | fixed
      fixed_delay_s: 0.0
      max_delay_s: 0.010          # never compensates more than this
      order: 1                    # 1 (robust) or 2
      delay_rate_s_per_s: 0.01    # slew of the compensated delay
      accel_filter_s: 0.005
    emulator:
      enabled: false              # true: run the bench emulator inside this node's process (the
                                  # virtual bus is per process); emulator.<key> overrides <key>
                                  # of the bench_emulator defaults (panto_ros/bench/launch.py)

bench_emulator:
  ros__parameters:
    can:
      interface: virtual
      channel: panto_bench
      bitrate: 1000000
      receive_own_messages: false
      tx_timeout_s: 0.0
    dbc_path: ""
    step_period_s: 0.001
    actuator:
      bandwidth_hz: 80.0          # natural frequency of the 2nd-order position loop
      damping_ratio: 0.7
      transport_delay_s: 0.003    # command -> actuator reference (<= 1 s)
      max_velocity_m_s: 1.6
      end_stop_m: 0.070
      initial_stroke_m: 0.0
      activation_window_m: 0.001  # |CmdStroke - stroke| allowed when going ACTIVE
      safe_stop_decel_m_s2: 20.0
      estop_decel_m_s2: 50.0
      max_following_error_m: 0.01
    damper:
      backend: auto               # auto | model (panto_ros.model.damper) | builtin (pure Python)
      model: simplified           # project: linear, simplified, full; builtin: linear, bilinear
      params_file: ""             # project model parameters; "" = config/pantograph.yaml
      case: 0                     # project damper case; 0 = the file's damper.case
      # overrides: {damper.cases.2.C0: 9000.0}   # project model dotted overrides
      # params: {c_low_n_s_m: 8000.0, c_high_n_s_m: 2000.0, v_knee_m_s: 0.1}  # builtin only
    sensor:
      force_noise_std_n: 5.0
      force_resolution_n: 0.5
      force_range_n: 20000.0
      stroke_noise_std_m: 0.0
      stroke_resolution_m: 0.000001
      seed: 1
    thermal:
      ambient_c: 20.0
      initial_c: 20.0
      heat_capacity_j_k: 2000.0
      resistance_k_w: 0.5
      max_c: 120.0
    limits:
      force_trip_n: 19500.0
    watchdog:
      command_timeout_s: 0.020
      max_counter_delta: 3
      max_invalid_commands: 5
      reset_cycles: 10
    timing:
      fb2_period_s: 0.01
      heartbeat_period_s: 0.1
    inject:                       # fault injection for host tests (all off)
      rx_drop_probability: 0.0
      tx_drop_probability: 0.0
      tx_crc_error_probability: 0.0
      tx_counter_jump_probability: 0.0
      spacing: 3
      seed: 0
      stroke_freeze_after_s: -1.0 # s after the first ACTIVE; < 0 off (frames stay well-formed)
      force_stuck_after_s: -1.0
      valve_stuck_after_s: -1.0
