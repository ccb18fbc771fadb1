# Parameter set of the pantograph-catenary-damper model (paper Sect. 2).
#
# Every leaf is {value, unit, source}.  Source labels follow ../shared/reference/parameters.md:
#   P  stated in the paper (DOI 10.1007/s11071-019-04766-4)
#   S  published source, named;  L  public source of unclear origin;
#   D  self-consistent proposal without a source;  "calibrated to ..." where we chose it.
# Frame: x forward, y up, heights from the top of the base frame.  The lower-arm hinge O is
# at height y_O; the pull-rod ground hinge A sits at (l0, -h0) from O (the paper's own
# symbols, see the note in parameters.md section 4).
geometry:
  y_O:   {value: 0.050,  unit: m,   source: "D parameters.md §4 (O 0.05 m above the base frame)"}
  l0:    {value: 0.100,  unit: m,   source: "D parameters.md §4 (pull-rod hinge 0.100 m ahead of O)"}
  h0:    {value: 0.316,  unit: m,   source: "D parameters.md §4 (pull-rod hinge 0.316 m below O)"}
  l1:    {value: 1.652,  unit: m,   source: "D parameters.md §4 (pull rod)"}
  l2:    {value: 0.169,  unit: m,   source: "D parameters.md §4 (upper-arm lever beyond the elbow)"}
  l3:    {value: 1.600,  unit: m,   source: "D parameters.md §4 (lower arm)"}
  l4:    {value: 1.850,  unit: m,   source: "D parameters.md §4 (upper arm, elbow to E)"}
  beta:  {value: 138.27, unit: deg, source: "D parameters.md §4"}
  alpha_min: {value: 2.0,  unit: deg, source: "calibrated to: working range covers the folded position (4.0 deg) with margin"}
  alpha_max: {value: 36.0, unit: deg, source: "calibrated to: working range covers the operating position (28.6 deg) and raising overshoot"}
masses:
  m1:    {value: 2.5,   unit: kg,  source: "D parameters.md §4 (pull rod)"}
  l_m1:  {value: 0.826, unit: m,   source: "D: centre of the pull rod, l1/2"}
  J1:    {value: 2.2743, unit: kg m^2, source: "D: uniform rod about its ground hinge, m1 l1^2/3"}
  m3:    {value: 12.0,  unit: kg,  source: "D parameters.md §4 (lower arm)"}
  l_m3:  {value: 0.720, unit: m,   source: "D parameters.md §4 (0.45 l3 from O)"}
  J3:    {value: 8.7808, unit: kg m^2, source: "D: uniform rod about O, m3 (l3^2/12 + l_m3^2)"}
  m4:    {value: 7.0,   unit: kg,  source: "D parameters.md §4 (upper arm)"}
  l_m4:  {value: 0.740, unit: m,   source: "D parameters.md §4 (0.40 l4 from the elbow)"}
  J4:    {value: 1.9965, unit: kg m^2, source: "D: uniform rod about its own centre, m4 l4^2/12"}
head:
  m_h:   {value: 7.2,   unit: kg,    source: "D parameters.md §4 (cf. DSA380 head 7.12 kg, S/L)"}
  k_h:   {value: 7000.0, unit: N/m,  source: "D parameters.md §4 (0.10 m -> 0.09 m head offset at 70 N)"}
  c_h:   {value: 10.0,  unit: N s/m, source: "D parameters.md §4"}
  l_h:   {value: 0.110091, unit: m,  source: "calibrated to: head 0.100 m above E unloaded and 0.090 m at 70 N (paper's heights 0.27/0.17 and 1.719/1.629 m), l_h = 0.09 + (F_u + m_h g)/k_h"}
catenary:
  k0:    {value: 3684.5, unit: N/m, source: "L parameters.md §2 (public Simulink script)"}
  a1:    {value: 0.4665, unit: "1", source: "L parameters.md §2"}
  a2:    {value: 0.0832, unit: "1", source: "L parameters.md §2"}
  a3:    {value: 0.2603, unit: "1", source: "L parameters.md §2"}
  a4:    {value: -0.2801, unit: "1", source: "L parameters.md §2"}
  a5:    {value: -0.3364, unit: "1", source: "L parameters.md §2"}
  L_c:   {value: 65.0,  unit: m, source: "D parameters.md §2 (fits the paper's 0.85/1.77 Hz at 200 km/h)"}
  L_d:   {value: 10.8333, unit: m, source: "D parameters.md §2 (L_c/6, fits 5.2/2.6 Hz)"}
actuator:
  F_u:   {value: 70.0, unit: N, source: "S: static contact force 70 N (DSA200 data sheet; Wang, Liu et al.); paper Eq. 16"}
  tau:   {value: 0.0,  unit: s, source: "P: the paper's actuator is ideal (no lag); a lag is an extension (parameters.md §5)"}
  dead_time: {value: 0.0, unit: s, source: "P: ideal actuator, no delay"}
  aero_c2: {value: 0.0, unit: N/(km/h)^2, source: "P: the paper has no aerodynamic uplift; S/L value 0.00095 is an extension (parameters.md §3)"}
  hinge_friction: {value: 0.0, unit: N m, source: "P: the paper has no hinge friction; ±10-20 N m is an extension (parameters.md §5)"}
  friction_omega: {value: 0.01, unit: rad/s, source: "calibrated to: tanh smoothing of hinge friction, well below the 0.05-1 rad/s of raising/lowering"}
base_stop:
  y_stop: {value: 0.17723, unit: m, source: "calibrated to: joint E rests at 0.170 m on the stop under the frame's weight (paper's folded height): 0.170 + 137.45 N / k_stop"}
  k_stop: {value: 19000.0, unit: N/m, source: "calibrated to: the paper's impact frequencies, 4.2 Hz (Fig. 18 momentum) and 13.8 Hz (Fig. 17 acceleration) as the two modes of the folded frame on the stop (3.54 kg at E) with the head on its suspension (7.2 kg, 7000 N/m): 4.17 and 13.9 Hz"}
  c_stop: {value: 150.0, unit: N s/m, source: "calibrated to: a few rebounds after impact, as Fig. 16b (damping ratio 0.29 of the frame on the stop); E at rest (< 2 mm/s) 3 s after the impact"}
mounting:
  l:     {value: 0.25, unit: m,   source: "D parameters.md §4 (damper crank on the lower arm)"}
  gamma: {value: 90.0, unit: deg, source: "D parameters.md §4"}
  x_d:   {value: 0.45, unit: m,   source: "D parameters.md §4"}
  y_d:   {value: 0.05, unit: m,   source: "D parameters.md §4"}
damper:
  model: {value: simplified, unit: "-", source: "P: Eqs. 41-42 (the paper's model)"}
  case:  {value: 2, unit: "-", source: "P: Case 2 (medium), the paper's nominal damper"}
  s0:    {value: 0.460, unit: m, source: "calibrated to: mid-stroke so that the folded position (s = 0.526 m) lies 4 mm inside full extension"}
  s_a:   {value: 0.140, unit: m, source: "calibrated to: stroke covering raising overshoot (x = -0.056 m, Case 3) to folded (x = +0.066 m)"}
  s1:    {value: 0.046, unit: m, source: "calibrated to (issue 3, lowering): shielding zone b-c-d 46 mm (E below 0.85 m); search with the paper's lowering orderings as targets, see the issue-3 report"}
  ds1:   {value: 0.006, unit: m, source: "calibrated to (issue 3, lowering): orifice pair offset (Eq. 42), with s1"}
  ds2:   {value: 0.015, unit: m, source: "calibrated to (issue 3, lowering): orifice pair spacing (Eq. 42), with s1"}
  D:     {value: 0.032, unit: m, source: "D parameters.md §4 (bore)"}
  d:     {value: 0.012, unit: m, source: "D parameters.md §4 (rod)"}
  d0:    {value: 0.00060, unit: m, source: "calibrated to (issue 3, lowering): constant orifice; with d1 the orifice law grows 12.8x from A_5 to A_0 instead of 52x, so no single stage dominates the braking (parameters.md §6: about half of the D value 1.0 mm)"}
  d1:    {value: 0.00045, unit: m, source: "calibrated to (issue 3, lowering): six rod orifices (parameters.md §6: well below the D value 1.2 mm)"}
  d2:    {value: 0.00085, unit: m, source: "calibrated to (issue 3, lowering): outflow orifices of A_f (Eq. 26); sets k11"}
  d3:    {value: 0.00085, unit: m, source: "calibrated to (issue 3, lowering): outflow orifices of A_f (Eq. 26); sets k11"}
  d4:    {value: 0.00085, unit: m, source: "calibrated to (issue 3, lowering): outflow orifice of A_f (Eq. 26); sets k11"}
  rho:   {value: 870.0, unit: kg/m^3, source: "D parameters.md §4 (mineral damper oil)"}
  Cd1:   {value: 0.7, unit: "1", source: "D parameters.md §4 (discharge coefficient)"}
  k13_ratio: {value: 1.0, unit: "1", source: "calibrated to: full model's Eq. 39 equals F_const at |xdot| = v_ref"}
  v_ref: {value: 0.05, unit: m/s, source: "calibrated to: typical damper speed in operation and raising (|ds/dalpha| 0.2 m/rad x 0.25 rad/s)"}
  compression_law: {value: tanh, unit: "-", source: "calibrated to: parameters.md §6 (a law viscous at low speed that saturates at F_const; Eq. 39 also vanishes at xdot = 0): F = -F_const tanh(|xdot| / compression_v_t); 'tanh_c0' is the earlier F_const tanh(C0 |xdot| / F_const)"}
  compression_v_t: {value: 0.05, unit: m/s, source: "calibrated to: Case 2's F_const / C0 = 0.0505 m/s, the knee of the earlier case-wise law, so that the nominal damper keeps its compression law within 1 %; one value for every case, so that F_const sets the low-speed compression damping F_const / v_t (the paper: 'quickly becomes constant after saturation', no number); sensitivity in panto reproduce"}
  covering: {value: circular, unit: "-", source: "P Fig. 3b / Eq. 27: circular rod orifices d1 covered by the guide-seat edge; the open area falls by a circular segment over d1 of stroke, each orifice half covered at Eq. 42's bound ('step' = Eq. 42 as printed)"}
  full_ab: {value: eq31, unit: "-", source: "P Eq. 31 with A_6 (all rod orifices open) in a-b; 'fit' = least-squares fit of C0 over 0..v_ref (earlier default)"}
  C_lin: {value: 9500.0, unit: N s/m, source: "D: single-parameter linear baseline, equal to Case 2 C0"}
  cases:
    1:
      C0:      {value: 15570.0, unit: N s/m, source: "P: Case 1, Sect. 3.1"}
      F_const: {value: 927.7,  unit: N, source: "P: Case 1"}
      bcd_level: {value: 3.2, unit: "1", source: "calibrated to (issue 3, lowering; re-checked on the circular covering, issue 15): 'maximum damping in b-c-d' (P, not numeric); factor on the whole orifice law k11 (1 + A_f^2/A_n^2) of b-c-d, i.e. every orifice area (A_f and A_n) scaled by 1/sqrt(3.2) = 0.56 against Case 2"}
    2:
      C0:      {value: 9500.0, unit: N s/m, source: "P: Case 2"}
      F_const: {value: 480.0,  unit: N, source: "P: Case 2"}
      bcd_level: {value: 1.0, unit: "1", source: "calibrated to: 'medium damping in b-c-d' (P, not numeric); the reference level (the orifice law of the dimensions d0-d4)"}
    3:
      C0:      {value: 4000.0, unit: N s/m, source: "P: Case 3"}
      F_const: {value: 31.0,   unit: N, source: "P: Case 3"}
      bcd_level: {value: 0.32, unit: "1", source: "calibrated to (issue 3, lowering; re-checked on the circular covering, issue 15): 'minimum damping in b-c-d' (P, not numeric); factor on the whole orifice law of b-c-d, i.e. every orifice area (A_f and A_n) scaled by 1/sqrt(0.32) = 1.77 against Case 2"}
