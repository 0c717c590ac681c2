"""Error of the thesis's Taylor forward kinematics (Eq. 3.4) over the workspace, next to the thesis's figures."""

import math

import numpy as np

from ropeclean_drake.physics import kinematics as k
from ropeclean_drake.model import thesis


def main(n: int = 61):
    geom = k.Geometry.default()
    errors, undefined, stroke_rel = [], 0, []
    for x1 in np.linspace(geom.x1_min, geom.x1_max, n):
        for x2 in np.linspace(-geom.x2_max, geom.x2_max, n):
            q = k.inverse(geom, x1, x2)
            h = k.ends_from_pose(geom, x1, x2)
            try:
                ht = k.forward_taylor(geom, *q)
            except ValueError:
                undefined += 1
                continue
            for a, b in zip(ht, h):
                errors.append((a - b) * 1000)
                stroke_rel.append((a - b) / b * 100)
    e = np.array(errors)
    worst = e[np.argmax(np.abs(e))]
    print(f"Taylor forward kinematics (3.4) error in h1, h2 over x1 in [{geom.x1_min}, {geom.x1_max}] m, "
          f"|x2| <= {geom.x2_max_deg} deg ({n}x{n} grid)")
    print(f"{'':12s}{'ours':>10s}{'thesis':>10s}")
    print(f"{'max (mm)':12s}{worst:10.2f}{thesis.TAYLOR_FK_ERROR_MM['max']:10.2f}")
    print(f"{'max (%)':12s}{np.array(stroke_rel)[np.argmax(np.abs(e))]:10.2f}{thesis.TAYLOR_FK_ERROR_MM['max_percent']:10.2f}")
    print(f"{'mean (mm)':12s}{e.mean():10.2f}{thesis.TAYLOR_FK_ERROR_MM['mean']:10.2f}")
    print(f"{'std (mm)':12s}{e.std():10.2f}{thesis.TAYLOR_FK_ERROR_MM['std']:10.2f}")
    print(f"undefined (|q - b| > l): {undefined} of {n * n} poses, all at |x2| > "
          f"{min(abs(math.degrees(x2)) for x1 in np.linspace(geom.x1_min, geom.x1_max, n) for x2 in np.linspace(-geom.x2_max, geom.x2_max, n) if _undef(geom, x1, x2)):.1f} deg"
          if undefined else "undefined: none")
    inside = [abs(v) for (x1, x2), v in _errors_by_pose(geom, n) if abs(x2) <= math.pi / 18]
    print(f"within the thesis's own validity |x2| < 10 deg: max |error| {max(inside):.2f} mm")


def _undef(geom, x1, x2):
    try:
        k.forward_taylor(geom, *k.inverse(geom, x1, x2))
        return False
    except ValueError:
        return True


def _errors_by_pose(geom, n):
    for x1 in np.linspace(geom.x1_min, geom.x1_max, n):
        for x2 in np.linspace(-geom.x2_max, geom.x2_max, n):
            q = k.inverse(geom, x1, x2)
            try:
                ht = k.forward_taylor(geom, *q)
            except ValueError:
                continue
            h = k.ends_from_pose(geom, x1, x2)
            yield (x1, x2), max(abs(ht[0] - h[0]), abs(ht[1] - h[1])) * 1000


if __name__ == "__main__":
    main()
