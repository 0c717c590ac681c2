title: "0.4 Hz, 30 mm sine + brush 100 rpm, 3 mm"
source: "Fig. 5.12, Table 5.8"
kind: simulation
duration: 11.0
brush: general
brush_rpm: 100.0
wall:
  - {kind: sine, amplitude: 0.030, frequency: 0.4, start: 1.0}
thesis:
  ftic: {max_min: 49.36, std: 16.57}
  ftic+dob: {max_min: 15.15, std: 4.78}
  ftic+dob+smc: {max_min: 6.05, std: 1.43}
