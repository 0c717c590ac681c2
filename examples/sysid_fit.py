"""How well a frequency-response experiment pins the two-pole-one-zero model (Sec. 4.2.1.1).

For Pn of Eq. (4.23) with 1 % complex noise, the spread of each fitted coefficient over 200
noise draws, for the thesis's experiment (0.1-1.5 Hz, 6 points), the same in the thesis's family
(a1, b0 fixed), and a wide experiment (0.05-20 Hz, 60 points).
"""

import math

import numpy as np

from ropeclean_drake.analysis import sysid


def main(draws: int = 200):
    pn = sysid.thesis_nominal_plant()
    designs = {
        "thesis: 0.1-1.5 Hz, 6 points, 4 free": (np.array(sysid.DEFAULT_FREQS_HZ), None),
        "thesis family (a1, b0 fixed)": (np.array(sysid.DEFAULT_FREQS_HZ), sysid.THESIS_FAMILY),
        "wide: 0.05-20 Hz, 60 points, 4 free": (np.logspace(np.log10(0.05), np.log10(20), 60), None),
    }
    print(f"{'design':40s}" + "".join(f"{'p95 |d' + k + '|':>12s}" for k in sysid.COEFFICIENTS))
    for label, (f, fixed) in designs.items():
        errs = {k: [] for k in sysid.COEFFICIENTS}
        H = pn.frequency_response(f)
        for seed in range(draws):
            rng = np.random.default_rng(seed)
            noisy = H * (1 + 0.01 * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) / math.sqrt(2))
            fit = sysid.fit_two_pole_one_zero(f, noisy, fixed=fixed)
            for k in sysid.COEFFICIENTS:
                errs[k].append(abs(getattr(fit, k) / getattr(pn, k) - 1))
        print(f"{label:40s}" + "".join(f"{100 * np.percentile(errs[k], 95):11.1f}%" for k in sysid.COEFFICIENTS))


if __name__ == "__main__":
    main()
