# Geometry of the 2-DOF parallel-link cleaning unit (thesis Fig. 3.1, Eq. 3.1-3.3).
# The thesis does not print b, l, d or the lead; these values are this project's choice
# (see README "Geometry"): they cover the 150 mm stroke and +/-13 deg contact angle of
# Sec. 2.2.2 while keeping every link 20-82 deg from the head normal, away from both
# singular configurations.
b: 0.15            # m, lateral offset of each link's hinge on the platform from the centre line
l: 0.45            # m, link length (hinge to ball-screw nut)
d: 0.65            # m, half distance between the two brush pads / load cells along the head
lead: 0.01         # m per revolution of the ball screw (q = phi / (2 pi) * lead, Eq. 3.1)
x1_min: 0.20       # m, head distance from the platform, fully retracted
x1_max: 0.35       # m, fully extended (stroke 150 mm, Sec. 2.2.2)
x2_max_deg: 13.0   # deg, largest contact angle (Sec. 2.2.2)
min_link_angle_deg: 10.0  # deg, required margin from a singular (straight or folded) link
