# Monte-Carlo distributions (ropeclean montecarlo --distributions default). docs/montecarlo.md's
# "Monte-Carlo" section states where each range comes from; the short form:
#
# a0 of Pn (4.23): its identified band, +-2 % per side, uniform.
a0_scale: [0.98, 1.02]
# Contact per wall material and brush: ke and be as scales of the identified 2.29 N/mm and
# 0.062 N s/mm (general brush on glass at 30 N, Sec. 4.2.1.1), log-uniform. be is b1 / a0, so its
# range is b1's band (+-100 %; log-uniform needs a lower end above zero: 0.1). The thesis identified one brush on
# one wall: the other ranges are assumptions. The spiral brush's bristles are sparser (its
# eccentricity response is 0.64/1.13 of the general one's, Table 5.10), so it may be softer;
# stone's rough face engages the bristle tips earlier, so it may be stiffer.
contact:
  glass:
    general: {ke_scale: [0.8, 1.25], be_scale: [0.1, 2.0]}
    spiral:  {ke_scale: [0.5, 1.1],  be_scale: [0.1, 2.0]}
    v:       {ke_scale: [0.7, 1.2],  be_scale: [0.1, 2.0]}
  stone:
    general: {ke_scale: [1.0, 1.6],  be_scale: [0.1, 2.0]}
    spiral:  {ke_scale: [0.7, 1.4],  be_scale: [0.1, 2.0]}
    v:       {ke_scale: [0.9, 1.5],  be_scale: [0.1, 2.0]}
# Brushed scenarios only: eccentricity as a scale of the brush's amplitude (uniform), its phase per
# side (uniform over a turn, always drawn) and its speed (the thesis's 100-300 rpm, uniform).
brush_amplitude_scale: [0.5, 1.5]
brush_rpm: [100.0, 300.0]
# Load cells: noise standard deviation per sample (N), log-uniform around the modelled 0.05 N.
load_cell_noise_std: [0.02, 0.2]
# Stroke position at the start (x1, m): mid-stroke 0.275 m +-15 mm (stroke 0.20-0.35 m).
stroke_x1: [0.26, 0.29]
# The wall: the scenario's own.
wall: {source: scenario}
