title: "bench: 50 mm step, rotating brush"
source: "Fig. 5.22, Table 5.11 (without / with DOB)"
kind: experiment
duration: 11.0
gains: thesis-tuned
brush: general
brush_rpm: 100.0
wall:
  - {kind: step, amplitude: 0.050, start: 1.0}
thesis:
  ftic: {max_min: 97.5, std: 15.7}
  ftic+dob: {max_min: 13.6, std: 1.8}
