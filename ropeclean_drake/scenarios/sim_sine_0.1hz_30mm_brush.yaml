title: "0.1 Hz, 30 mm sine + brush 100 rpm, 3 mm"
source: "Fig. 5.11, Table 5.7"
kind: simulation
duration: 21.0
brush: general
brush_rpm: 100.0
wall:
  - {kind: sine, amplitude: 0.030, frequency: 0.1, start: 1.0}
thesis:
  ftic: {max_min: 40.05, std: 12.07}
  ftic+dob: {max_min: 8.68, std: 3.78}
  ftic+dob+smc: {max_min: 6.05, std: 1.19}
