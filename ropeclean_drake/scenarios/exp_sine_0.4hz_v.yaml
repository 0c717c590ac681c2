title: "bench: 0.4 Hz, 30 mm sine, v brush"
source: "Fig. 5.19(b), Table 5.10"
kind: experiment
duration: 11.0
gains: thesis-tuned
brush: v
brush_rpm: 100.0
wall:
  - {kind: sine, amplitude: 0.030, frequency: 0.4, start: 1.0}
thesis:
  ftic: {max_min: 18.9, std: 4.34}
  ftic+dob: {max_min: 10.8, std: 2.17}
  ftic+dob+smc: {max_min: 9.0, std: 1.78}
