# ropeclean tune: among the certified candidates, no worse nominally first, the lowest objective that the verification passed (module docstring of montecarlo/tune.py)
# ropeclean tune --screen 300 --screen-draws 200 --budget 16 --draws 8 --seed 4 (1817 s on 2 cores, shared with a Monte-Carlo run)
# objective 1.137 (the worst over ['sim_sine_0.4hz_30mm_brush', 'sim_sine_0.1hz_30mm'] x ['ftic+dob', 'ftic+dob+smc'] of p95 STD / thesis-tuned's, 8 draws, seed 4, linear station; 300 candidates screened over 200 predicted draws, 266 certified, 16 simulated; screen 4.614)
#   sim_sine_0.1hz_30mm ftic+dob: p95 STD 0.244 N (thesis-tuned: 0.825 N)
#   sim_sine_0.1hz_30mm ftic+dob+smc: p95 STD 0.093 N (thesis-tuned: 0.215 N)
#   sim_sine_0.4hz_30mm_brush ftic+dob: p95 STD 10.834 N (thesis-tuned: 81.776 N)
#   sim_sine_0.4hz_30mm_brush ftic+dob+smc: p95 STD 11.196 N (thesis-tuned: 9.847 N)
# certificates: Lambda Hurwitz True, 27 band plants all stable, min gain margin 18.4 dB, min phase margin 114.1 deg, ||W2 T'|| 0.821, nut speed 0.059 m/s
# nominal (linear): no worse than the scenarios' own gains within 2%: True; worst sim_step_30mm_brush ftic+dob+smc 5.886 N against 5.960 N
# verified on the multibody station, every thesis scenario: no worse True; worst sim_step_30mm_brush ftic+dob+smc 10.115 N against 9.989 N
# base design: robust (the lines above are its own; a stage it had was the first candidate)
# ropeclean tune --base robust --seed 4 --stage-trials 20 --stage-draws 32 --stress 12 --screen-draws 200 --plant linear --verify-plant multibody --verify-top 3 (1894 s)
# brush stage: ropeclean tune's stage search (montecarlo/stage_search.py), 20 candidates (19 certified and simulated), above 100-250 rpm; draws stratified by brush severity (12 harshest of 200, 32 random; sim_sine_0.4hz_30mm_brush 43 simulated per mode), seed 4, linear station, under the supervisor
# the first candidate was the base design's own stage
# objective 0.142 (without a stage 0.531): the mean over the DOB modes of (weighted p50 + p95) / 2 over thesis-tuned's p95
#   sim_sine_0.4hz_30mm_brush ftic+dob: weighted p95 14.129 N, p50 11.084 N, 2 taken over (without a stage 79.633 / 6.170 N, 13; thesis-tuned 78.883 / 15.157 N, 17)
#   sim_sine_0.4hz_30mm_brush ftic+dob+smc: weighted p95 13.335 N, p50 6.100 N, 3 taken over (without a stage 78.376 / 2.433 N, 13; thesis-tuned 77.948 / 3.728 N, 11)
# the best 3 scored again on the multibody station, same draws (objective there, on the search's station; chosen: the lowest of the larger):
#   above 129.3 rpm, Q 2.34 Hz, layer 45.9 N: 0.156 (0.142)
#   above 165.0 rpm, Q 2.00 Hz, layer 12.0 N: 0.145 (0.142)  <- chosen
#   above 228.4 rpm, Q 2.46 Hz, layer 48.5 N: 0.140 (0.327)
# the stage's certificates: 27 band plants all stable, min gain margin 21.4 dB, min phase margin 114.1 deg, ||W2 T'|| 0.533, nut speed 0.067 m/s; no thesis scenario runs its brush above 100 rpm, so none sees it
gains:
  M: 288.60971193741193
  B: 256809.26616099966
  k0: 313507.55641246954
  kp: 5.687907764629104
  kd: 0.0019633049418284533
  ki: 2.6077839088090458
  eta: 12.67059933524548
dob:
  cutoff_hz: 3.8066603828675984
  kind: binomial
smc:
  c: 1.0
  lam: 7.0024839630299525
  switching_gain: 0.004377670379614513
  boundary_layer: 4.025340519227224
brush_schedule:
- above_rpm: 165.0
  dob:
    cutoff_hz: 2.0
  smc:
    boundary_layer: 12.0
