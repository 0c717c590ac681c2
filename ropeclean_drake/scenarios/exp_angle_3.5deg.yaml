title: "bench: +-3.5 deg wall angle, rotating brush"
source: "Fig. 5.23, Table 5.12 (without / with DOB); 0.1 Hz assumed"
kind: experiment
duration: 21.0
gains: thesis-tuned
brush: general
brush_rpm: 100.0
wall:
  - {kind: sine, channel: angle, amplitude: 0.061087, frequency: 0.1, start: 1.0}
thesis:
  ftic: {max_min: 23.1, std: 5.5}
  ftic+dob: {max_min: 6.8, std: 1.3}
