# Lowering (Sect. 3.4): from operating height, uplift removed at t = 0; the frame falls under
# gravity against the damper (extension) and comes to rest on the base frame.
name: lowering
description: "Lowering from 1.719 m to rest on the base frame (Sect. 3.4)"
speed_kmh: 0.0          # D: stationary lowering (the paper allows stationary or moving)
duration: 5.0           # P: the paper simulates 5 s of lowering
initial: in_contact
actuator: {level0: 1.0, level1: 0.0, t_switch: 0.0}
wire_collector_height: 1.719
metrics: lowering
