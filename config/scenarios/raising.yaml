# Raising (Sect. 3.2): stationary vehicle, collector from 0.27 m (joint E resting on the base
# frame at 0.17 m) until stable contact.  The ideal uplift is switched on at t = 0.
name: raising
description: "Raising from the folded position to stable contact, stationary (Sect. 3.2)"
speed_kmh: 0.0          # P: the vehicle is stationary when raising
duration: 5.0           # P: the paper simulates 5 s of raising
initial: on_stop        # P: collector 0.27 m, joint E 0.17 m
actuator: {level0: 0.0, level1: 1.0, t_switch: 0.0}
wire_collector_height: 1.719   # P: operating collector height; sets the wire height y_c
metrics: raising
