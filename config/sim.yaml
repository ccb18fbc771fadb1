# Node parameters of the simulation graph (ROS 2 format; `--ros-args --params-file config/sim.yaml`).
# Model values live in config/pantograph.yaml (with their sources); these choose what to run.
#
# Everything is under `/**` (every node takes the names it declares and ignores the rest), and
# on purpose: in rcl a node-scoped block (`sim_node:`) beats `/**`, while `-p name:=value` is a
# `/**` assignment -- so with node-scoped blocks here `ros2 run ... --params-file sim.yaml
# -p duration:=5.0` silently kept this file's value. Within `/**` the last assignment wins, so
# `-p` after `--params-file` and the launch files' arguments override this file.
/**:
  ros__parameters:
    # all physics nodes (sim_node, catenary_node, damper_node)
    case: 2                    # P: the paper's medium damper (Case 2)
    params_file: ""            # "" = the packaged config/pantograph.yaml
    # sim_node and catenary_node
    scenario: operating        # raising | operating | lowering | force_pulse | displacement_pulse
    speed_kmh: -1.0            # negative: the scenario's (operating: 200 km/h, P)
    # sim_node
    duration: -1.0             # negative: the scenario's; 0: until stopped
    mode: lockstep             # lockstep (deterministic) | realtime (wall-clock 1 kHz)
    rate_hz: 1000.0            # P: ODE3 with a 1 ms step
    method: ode3
    lockstep_timeout_s: 1.0    # safe state after this long without a damper force (lockstep)
    realtime_timeout_s: 0.02   # ... (realtime: 20 cycles)
    spin_s: 0.0003             # realtime: busy-wait before each deadline [s]; calibrated to this VM's sleep overshoot (78-145 us median); on one vCPU 0.1 ms and 0 measured worse (more vCPU halts)
    wait_for_subscribers: 0    # set 1 when recording, so the recorder sees step 0
    wait_for_view: false       # set by view:=true: the live viewer sees step 0
    publish_clock: true
    # damper_node
    model: simplified          # linear | simplified | full
    damper_model: ""           # a model file from `panto diagnose` (overrides model)
    temperature_c: 20.0        # D: oil temperature [degC] for temperature-dependent extensions
