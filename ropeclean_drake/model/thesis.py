"""The thesis's numbers, stated once, in the thesis's own units, with their equation numbers.

Everything else converts from here (``model.units``). Units as printed: force in N, position
in mm, time in s.
"""

from __future__ import annotations

# Nominal plant of the cleaning unit, command position (mm) -> contact force (N), Eq. (4.23):
#   Pn(s) = (b1 s + b0) / (s^2 + a1 s + a0)
PN_B1 = 28.0      # N s / mm   (band: +-100 %)
PN_B0 = 1030.0    # N / mm
PN_A1 = 35.0      # 1/s
PN_A0 = 450.0     # 1/s^2      (band: +-2 %)
PN_BAND = {"b1": 1.00, "a0": 0.02}   # relative half-widths of the identified band, Eq. (4.23)

# Uncertainty weight, Eq. (4.27): W2 = (1 + s/0.004)/(1 + s/0.0001) * (1 + s/0.6)/(1 + s/25)
W2_CORNERS = {"zero_1": 0.004, "pole_1": 0.0001, "zero_2": 0.6, "pole_2": 25.0}  # rad/s

# Operating point (Sec. 2.3, Sec. 5.1)
FORCE_REFERENCE = 30.0   # N
BRUSH_RPM_RANGE = (100.0, 300.0)
WALL_DISTURBANCE_MAX_MM = 100.0
WALL_DISTURBANCE_BAND_HZ = 0.4   # "more than 90 % below 0.4 Hz"

# Frequency-response experiment of Sec. 4.2.1.1
SYSID_AMPLITUDE_MM = 8.0
SYSID_BAND_HZ = (0.1, 1.5)

# Taylor forward kinematics error, Sec. 3.1 (mm)
TAYLOR_FK_ERROR_MM = {"max": -8.78, "max_percent": -5.28, "mean": -0.52, "std": 1.22}


# Pn = servo x contact: 450/(s^2 + 35 s + 450) x (ke + be s), Sec. 4.2.1.1; ke = b0/a0 = 2.289 and
# be = b1/a0 = 0.0622, as rounded for the calibration of the simulated contact:
CONTACT_STIFFNESS_N_PER_MM = 2.29
CONTACT_DAMPING_NS_PER_MM = 0.062
