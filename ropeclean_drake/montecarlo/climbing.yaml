# default.yaml, with each scenario's wall replaced by a multisine drawn from the climbing log's
# spectrum: 5 lines weighted by |X(f)|^2 below 2 Hz, random phases, scaled to a peak-to-peak drawn
# within the unit's 100 mm adjusting range. (Keys not given here are default.yaml's.)
wall: {source: spectrum, log: climbing_9m_min.csv, lines: 5, f_max_hz: 2.0, peak_to_peak_mm: [10.0, 100.0]}
