# Operating (Sect. 3.3.2): collector held on the wire at 1.719 m, moving at v km/h.  The run
# starts at the support that begins span 5 and the statistics use spans 5-7 (Figs. 11-13).
name: operating
description: "Running on the catenary, statistics over spans 5-7 (Sect. 3.3.2)"
speed_kmh: 200.0        # P: the operating study is at 200 km/h
duration: 20.0          # P: the paper simulates 20 s of operation
initial: in_contact     # P: collector 1.719 m, joint E 1.629 m
start_span: 5           # P: figures between the fifth and seventh spans
window_spans: [5, 7]
actuator: {level0: 1.0, level1: 1.0, t_switch: 0.0}
wire_collector_height: 1.719
metrics: operating
