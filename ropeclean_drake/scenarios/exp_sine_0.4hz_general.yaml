title: "bench: 0.4 Hz, 30 mm sine, general brush"
source: "Fig. 5.15(b), Table 5.10"
kind: experiment
duration: 11.0
gains: thesis-tuned
brush: general
brush_rpm: 100.0
wall:
  - {kind: sine, amplitude: 0.030, frequency: 0.4, start: 1.0}
thesis:
  ftic: {max_min: 27.1, std: 6.69}
  ftic+dob: {max_min: 13.8, std: 2.81}
  ftic+dob+smc: {max_min: 11.7, std: 2.32}
