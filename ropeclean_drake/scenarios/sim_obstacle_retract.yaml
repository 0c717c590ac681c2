title: "60 mm obstacle on the wall for 1.5 s: the supervisor retracts the unit and resumes"
source: "Sec. 2.4 (the unit is raised at obstacles); safety supervisor (ropeclean_drake.safety)"
kind: simulation
duration: 10.0
gains: thesis-tuned
wall:
  - {kind: step, amplitude: 0.060, start: 2.0, rise_time: 0.1}
  - {kind: step, amplitude: -0.060, start: 3.5, rise_time: 0.1}
