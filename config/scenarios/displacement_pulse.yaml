# Displacement pulse response (Sect. 3.3.1, Fig. 10): holding on the wire, the wire is lifted
# by a short pulse (e.g. a hard spot passing).
name: displacement_pulse
description: "Wire-height pulse while holding the wire (Fig. 10)"
speed_kmh: 0.0
duration: 5.0
initial: in_contact
actuator: {level0: 1.0, level1: 1.0, t_switch: 0.0}
wire_collector_height: 1.719
pulse: {kind: displacement, amplitude: 0.01, t_start: 0.5, width: 0.05}   # D: 10 mm for 50 ms
metrics: pulse
