title: "30 mm step rising over 0.5 s + brush 100 rpm, 3 mm (not in the thesis)"
source: "not in the thesis"
# An unseen disturbance for the robust design: the thesis's steps rise in about 20 ms, and their
# damping spike (about 280 N) is past the supervisor's 60 N limit, so every supervised run of them is taken over.
kind: simulation
duration: 11.0
brush: general
brush_rpm: 100.0
wall:
  - {kind: step, amplitude: 0.030, start: 1.0, rise_time: 0.5}
