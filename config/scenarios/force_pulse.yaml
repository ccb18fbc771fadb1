# Contact-force pulse response (Sect. 3.3.1, Fig. 9): holding on the wire, a positive force
# pulse on the pan-head.
name: force_pulse
description: "Positive force pulse on the pan-head while holding the wire (Fig. 9)"
speed_kmh: 0.0
duration: 5.0
initial: in_contact
actuator: {level0: 1.0, level1: 1.0, t_switch: 0.0}
wire_collector_height: 1.719
pulse: {kind: force, amplitude: 50.0, t_start: 0.5, width: 0.05}   # D: 50 N for 50 ms
metrics: pulse
