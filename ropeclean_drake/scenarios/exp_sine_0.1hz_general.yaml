title: "bench: 0.1 Hz, 30 mm sine, general brush"
source: "Fig. 5.15(a), Table 5.10"
kind: experiment
duration: 21.0
gains: thesis-tuned
brush: general
brush_rpm: 100.0
wall:
  - {kind: sine, amplitude: 0.030, frequency: 0.1, start: 1.0}
thesis:
  ftic: {max_min: 21.2, std: 6.04}
  ftic+dob: {max_min: 7.3, std: 1.63}
  ftic+dob+smc: {max_min: 5.2, std: 1.13}
