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
# brush_schedule: not from the tuner. Added by hand (control/brush_schedule.py, README "The brush
# schedule"): above 165 rpm of commanded brush speed the Q's cut-off drops from 3.8 to 2 Hz (the
# DOB's sensitive band, about 0.85-1.1 of the cut-off, leaves the brush's 2.75-5 Hz) and the SMC's
# layer widens from 4.0 to 12 N (its switching no longer chases the brush's ripple). Every thesis
# scenario runs its brush at 100 rpm, so none of them sees the stage. Certified: analyse --gains.
brush_schedule:
- above_rpm: 165.0
  dob:
    cutoff_hz: 2.0
  smc:
    boundary_layer: 12.0
