title: "bench: 0.1 Hz, 30 mm sine, spiral brush"
source: "Fig. 5.17(a), Table 5.10"
kind: experiment
duration: 21.0
gains: thesis-tuned
brush: spiral
brush_rpm: 100.0
wall:
  - {kind: sine, amplitude: 0.030, frequency: 0.1, start: 1.0}
thesis:
  ftic: {max_min: 15.0, std: 4.13}
  ftic+dob: {max_min: 3.0, std: 0.65}
  ftic+dob+smc: {max_min: 2.7, std: 0.64}
