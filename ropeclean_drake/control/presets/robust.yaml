# ropeclean tune: among the certified candidates, no worse nominally first, the lowest objective that the verification passed (module docstring of montecarlo/tune.py)
# ropeclean tune --budget 48 --draws 8 --seed 1 (3537 s on 2 cores, shared)
# objective 15.202 (the worst over ['sim_sine_0.4hz_30mm_brush', 'sim_sine_0.1hz_30mm'] x ['ftic+dob', 'ftic+dob+smc'] of p95 STD / thesis-tuned's, 8 draws, seed 1, linear station, 48 candidates, 39 certified)
#   sim_sine_0.1hz_30mm ftic+dob: p95 STD 0.316 N (thesis-tuned: 0.767 N)
#   sim_sine_0.1hz_30mm ftic+dob+smc: p95 STD 0.129 N (thesis-tuned: 0.198 N)
#   sim_sine_0.4hz_30mm_brush ftic+dob: p95 STD 9.103 N (thesis-tuned: 48.434 N)
#   sim_sine_0.4hz_30mm_brush ftic+dob+smc: p95 STD 64.040 N (thesis-tuned: 4.213 N)
# certificates: Lambda Hurwitz True, 27 band plants all stable, min gain margin 7.1 dB, min phase margin 116.3 deg, ||W2 T'|| 0.763, nut speed 0.061 m/s
# nominal (linear): no worse than the scenarios' own gains within 2%: True; worst sim_step_30mm_brush ftic+dob+smc 5.855 N against 5.960 N
# verified on the multibody station, every thesis scenario: no worse True; worst sim_step_30mm_brush ftic+dob+smc 9.985 N against 9.989 N
gains:
  M: 2936.8805678990775
  B: 150931.529802386
  k0: 316167.0654285756
  kp: 23.780702142589988
  kd: 0.010365486469543514
  ki: 1.1757350358479504
  eta: 6.452638745765129
dob:
  cutoff_hz: 2.636777963866579
  kind: binomial
smc:
  c: 1.0
  lam: 0.13027890620006266
  switching_gain: 0.008787619964058474
  boundary_layer: 6.9970586620568875
