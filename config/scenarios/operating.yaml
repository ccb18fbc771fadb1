# Operating (Sect. 3.3.2): collector held on the wire at 1.719 m, moving at v km/h.  The run
# starts at the first support; spans 1-4 are discarded (start transient: the frame
# starts at rest in static equilibrium) and the statistics use spans 5-7 (Figs. 11-13).
name: operating
description: "Running on the catenary, statistics over spans 5-7 (Sect. 3.3.2)"
speed_kmh: 200.0        # P: the operating study is at 200 km/h
duration: 20.0          # P: the paper simulates 20 s of operation
initial: in_contact     # P: collector 1.719 m, joint E 1.629 m
start_span: 1           # calibrated to: spans 1-4 (4.7 s at 200 km/h) discarded as start transient; measured: starting at span 3 instead moves Case 3's extreme share by 0.4 pp, at span 5 (no discard) by 2.7 pp
window_spans: [5, 7]    # P: figures between the fifth and seventh spans
actuator: {level0: 1.0, level1: 1.0, t_switch: 0.0}
wire_collector_height: 1.719
metrics: operating
