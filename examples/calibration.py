"""Calibration of the stations against Pn (Eq. 4.23): the Sec. 4.2.1.1 experiment, 8 mm, 0.1-1.5 Hz.

Prints |P/Pn| and the phase difference per frequency for the multibody station at mid-stroke,
at both ends of the stroke with the drive gains fixed at mid-stroke (as a real EPOS2 is), and the
linear station; then the two-pole-one-zero fit of each and the thesis's band.
"""

import numpy as np

from ropeclean_drake.model import thesis
from ropeclean_drake.analysis import sysid
from ropeclean_drake.station import StationConfig
from ropeclean_drake.station.config import MultibodyStationConfig


def main():
    pn = sysid.thesis_nominal_plant()
    cases = [
        ("multibody x1 = 0.275 m", StationConfig(kind="multibody")),
        ("multibody x1 = 0.21 m, gains of 0.275", StationConfig(kind="multibody", initial_pose=(0.21, 0.0), multibody=MultibodyStationConfig(servo_pose=(0.275, 0.0)))),
        ("multibody x1 = 0.34 m, gains of 0.275", StationConfig(kind="multibody", initial_pose=(0.34, 0.0), multibody=MultibodyStationConfig(servo_pose=(0.275, 0.0)))),
        ("linear", StationConfig(kind="linear")),
    ]
    freqs = sysid.DEFAULT_FREQS_HZ
    print("frequency (Hz):" + "".join(f"{f:>14.1f}" for f in freqs))
    for label, config in cases:
        fr = sysid.frequency_response_experiment(config, freqs)
        ratio = fr.response / pn.frequency_response(fr.freqs_hz)
        cells = "".join(f"{abs(r):8.3f}/{np.degrees(np.angle(r)):+5.1f}" for r in ratio)
        print(f"{label:38s}\n  |P/Pn| / deg:" + cells)
        fit = sysid.fit_two_pole_one_zero(fr.freqs_hz, fr.response).in_thesis_units()
        print("  fit (N, mm): " + ", ".join(f"{k} = {v:.1f}" for k, v in fit.items()))
    print(f"thesis band: b1 = {thesis.PN_B1} +-100 %, b0 = {thesis.PN_B0}, a1 = {thesis.PN_A1}, "
          f"a0 = {thesis.PN_A0} +-2 %")


if __name__ == "__main__":
    main()
