title: "climbing at 9 m/min over 15, 30 and 40 mm obstacles (synthetic log)"
source: "Sec. 5.1.1 (Fig. 5.2-5.4); log made by analysis.spectrum.climbing_log"
kind: simulation
duration: 30.0
gains: thesis-tuned
wall:
  # The platform-wall distance grows as the tracks climb an obstacle: the wall moves away from
  # the unit (negative offset).
  - {kind: log, file: climbing_9m_min.csv, scale: -1.0, start: 0.0}
