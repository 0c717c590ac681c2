title: "120 mm wall step toward the unit (beyond the stroke), back at 30 mm/s"
source: "ours: anti-windup at the stroke and speed limits"
kind: simulation
duration: 12.0
gains: thesis-tuned
window: [8.0, 12.0]
wall:
  - {kind: step, amplitude: 0.120, start: 1.0, rise_time: 0.2}
  - {kind: step, amplitude: -0.120, start: 4.0, rise_time: 4.0}
