title: "bench: 0.1 Hz, 30 mm sine, v brush"
source: "Fig. 5.19(a), Table 5.10"
kind: experiment
duration: 21.0
gains: thesis-tuned
brush: v
brush_rpm: 100.0
wall:
  - {kind: sine, amplitude: 0.030, frequency: 0.1, start: 1.0}
thesis:
  ftic: {max_min: 16.7, std: 4.27}
  ftic+dob: {max_min: 4.2, std: 0.94}
  ftic+dob+smc: {max_min: 4.1, std: 0.91}
