title: "0.4 Hz, 30 mm sine"
source: "Fig. 5.9, Table 5.4"
kind: simulation
duration: 11.0
wall:
  - {kind: sine, amplitude: 0.030, frequency: 0.4, start: 1.0}
thesis:
  ftic: {max_min: 48.43, std: 16.50}
  ftic+dob: {max_min: 6.80, std: 3.66}
  ftic+dob+smc: {max_min: 2.29, std: 1.32}
