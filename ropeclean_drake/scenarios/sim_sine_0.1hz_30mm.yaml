title: "0.1 Hz, 30 mm sine"
source: "Fig. 5.8, Table 5.3"
kind: simulation
duration: 21.0
wall:
  - {kind: sine, amplitude: 0.030, frequency: 0.1, start: 1.0}
thesis:
  ftic: {max_min: 37.66, std: 11.95}
  ftic+dob: {max_min: 4.33, std: 2.18}
  ftic+dob+smc: {max_min: 3.67, std: 1.04}
