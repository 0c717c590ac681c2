title: "30 mm step + brush 100 rpm, 3 mm"
source: "Fig. 5.10, Table 5.6"
kind: simulation
duration: 11.0
brush: general
brush_rpm: 100.0
wall:
  - {kind: step, amplitude: 0.030, start: 1.0}
thesis:
  ftic: {max_min: 178.51, std: 18.65}
  ftic+dob: {max_min: 174.36, std: 16.87}
  ftic+dob+smc: {max_min: 96.95, std: 6.07}
