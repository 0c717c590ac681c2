# ropeclean tune: the candidate with the lowest objective among those certified
# objective 0.585 (the worst over ['sim_sine_0.4hz_30mm_brush', 'sim_sine_0.1hz_30mm'] x ['ftic+dob', 'ftic+dob+smc'] of p95 STD / thesis-tuned's, 4 draws, seed 0, linear station, 80 candidates, 63 certified)
#   sim_sine_0.1hz_30mm ftic+dob: p95 STD 0.477 N (thesis-tuned: 0.844 N)
#   sim_sine_0.1hz_30mm ftic+dob+smc: p95 STD 0.085 N (thesis-tuned: 0.202 N)
#   sim_sine_0.4hz_30mm_brush ftic+dob: p95 STD 9.218 N (thesis-tuned: 16.472 N)
#   sim_sine_0.4hz_30mm_brush ftic+dob+smc: p95 STD 2.209 N (thesis-tuned: 3.776 N)
# certificates: Lambda Hurwitz True, 27 band plants all stable, min gain margin 34.8 dB, min phase margin 90.9 deg, ||W2 T'|| 0.654, nut speed 0.062 m/s
gains:
  M: 246.00245619565956
  B: 96959.21698993158
  k0: 229179.3490403929
  kp: 2.6772897976240544
  kd: 0.001981943575468987
  ki: 5.558706196713179
  eta: 0.5032614047575013
dob:
  cutoff_hz: 2.8510795967443565
  kind: binomial
smc:
  c: 1.0
  lam: 0.85141690688989
  switching_gain: 0.009175628837348468
  boundary_layer: 4.0500494104658635
