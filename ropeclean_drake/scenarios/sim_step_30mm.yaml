title: "30 mm step"
source: "Fig. 5.7, Table 5.2"
kind: simulation
duration: 11.0
wall:
  - {kind: step, amplitude: 0.030, start: 1.0}
thesis:
  ftic: {max_min: 182.35, std: 18.76}
  ftic+dob: {max_min: 181.06, std: 17.29}
  ftic+dob+smc: {max_min: 100.24, std: 6.51}
