"""``ropeclean sysid | spectrum | taguchi``: the data tools (Sec. 4.2.1.1, 5.1, 2.3)."""

from __future__ import annotations

import os
import sys
from pathlib import Path


def cmd_sysid(args) -> int:
    import numpy as np

    from .. import report
    from ..analysis import sysid
    from ..analysis.fit_diagnostics import fit_warnings
    from ..station import SIMULATED_KINDS, StationConfig
    from ..station.config import MultibodyStationConfig

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fixed = sysid.THESIS_FAMILY if args.thesis_family else None
    if args.station in SIMULATED_KINDS:
        config = StationConfig(kind=args.station)
        from tqdm import tqdm
        with tqdm(total=len(args.freqs), desc=f"sine experiment on the {args.station} station", unit="frequency",
                  file=sys.stderr) as bar:
            fr = sysid.frequency_response_experiment(config, args.freqs, threads=os.cpu_count() or 1,
                                                     progress=lambda f: bar.update(), amplitude=args.amplitude)
        delay = 2.5 * config.control_period if args.delay is None else args.delay
        source = f"{args.station} station, {args.amplitude * 1000:g} mm"
    else:
        t, cmd, force = sysid.load_bench_log(args.station)
        fr = sysid.response_from_log(t, cmd, force, args.freqs if args.freqs_given else None)
        delay = args.delay or 0.0
        source = f"log {args.station}"
    pn = sysid.thesis_nominal_plant()
    print(f"frequency response of {source} (pipeline delay taken out in the fit: {delay * 1000:g} ms)")
    print(f"{'f (Hz)':>8s} {'|P| (N/mm)':>11s} {'phase':>8s} {'|P/Pn|':>8s} {'dphase':>7s}")
    for f, h in zip(fr.freqs_hz, fr.response):
        r = h / pn.frequency_response(f)
        print(f"{f:8.2f} {abs(h) / 1000:11.3f} {np.degrees(np.angle(h)):8.1f} {abs(r):8.3f} {np.degrees(np.angle(r)):7.1f}")
    fit = sysid.fit_two_pole_one_zero(fr.freqs_hz, fr.response, delay=delay, fixed=fixed)
    print("fit (N, mm)" + (" in the thesis's family (a1, b0 fixed)" if fixed else "") + ": "
          + ", ".join(f"{k} = {v:.2f}" for k, v in fit.in_thesis_units().items()))
    for warning in fit_warnings(fr.freqs_hz, fr.response, fit, delay=delay, fixed=fixed):
        print(f"WARNING: {warning}")
    for name, b in sysid.inside_thesis_band(fit).items():
        print(f"  {name}: {100 * b['deviation']:+.1f} % from Pn, band +-{100 * b['half_width']:g} %: "
              f"{'inside' if b['inside'] else 'OUTSIDE'}")
    if args.spread and args.station in SIMULATED_KINDS:
        models = []
        for x1 in (0.21, 0.275, 0.34):
            cfg = StationConfig(kind=args.station, initial_pose=(x1, 0.0), multibody=MultibodyStationConfig(servo_pose=(0.275, 0.0)))
            r = sysid.frequency_response_experiment(cfg, args.freqs, amplitude=args.amplitude)
            models.append(sysid.fit_two_pole_one_zero(r.freqs_hz, r.response, delay=delay, fixed=fixed))
        bands = sysid.coefficient_bands(models)
        print("bands over the stroke (x1 = 0.21, 0.275, 0.34 m; drive gains of 0.275 m):")
        for name, b in bands.items():
            unit = 1000 if name in ("b1", "b0") else 1
            print(f"  {name} = {b['nominal'] / unit:.2f} +- {100 * b['half_width']:.0f} %")
        W2 = sysid.fit_uncertainty_weight(models, pn)
        print(f"fitted uncertainty weight (4.26): W2(s) = {W2}".replace("\n", " "))
    figure = out / "sysid.png"
    report.plot_sysid(fr, fit, figure, source)
    print(f"figure: {figure}")
    return 0


def cmd_spectrum(args) -> int:
    import csv

    from .. import report
    from ..analysis import spectrum
    from ..physics.disturbances import load_distance_log

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.generate:
        t, x = spectrum.climbing_log(duration=args.duration)
        with open(args.log, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["time", "distance"])
            writer.writerows(zip(t.round(4), x.round(6)))
        print(f"wrote a synthetic climbing log (9 m/min, obstacles 15/30/40/110 mm) to {args.log}")
    t, x = load_distance_log(Path(args.log), args.time_column, args.value_column)
    spec = spectrum.amplitude_spectrum(t, x, window=args.window, detrend=args.detrend)
    print(f"{args.log}: {len(t)} samples over {t[-1] - t[0]:.1f} s")
    print(f"energy below 0.4 Hz: {100 * spec.energy_share_below(0.4):.1f} %  (thesis: more than 90 %)")
    for share in (0.5, 0.9, 0.99):
        print(f"{100 * share:.0f} % of the energy lies below {spec.frequency_for_share(share):.3f} Hz")
    print("largest peaks: " + ", ".join(f"{f:.3f} Hz ({a * 1000:.2f} mm)" for f, a in spec.peaks(args.peaks)))
    figure = out / "spectrum.png"
    report.plot_spectrum(spec, figure, str(args.log))
    print(f"figure: {figure}")
    return 0


def cmd_taguchi(args) -> int:
    from .. import report
    from ..analysis import taguchi

    result = taguchi.analyse(taguchi.load_runs(args.data))
    print(f"{'run':>3s} {'A':>2s} {'B':>2s} {'C':>2s} {'n':>3s} {'S/N':>7s} {'printed':>8s} {'Eq.2.1 as printed':>18s}")
    for r in result["runs"]:
        note = "" if r["complete"] else "  (incomplete row)"
        print(f"{r['run']:3d} {r['A']:2d} {r['B']:2d} {r['C']:2d} {r['n']:3d} {r['sn']:7.2f} {r['sn_printed']:8.2f} "
              f"{r['sn_eq_2_1_as_printed']:18.2f}{note}")
    print("\nmean S/N per level (from the data; from the printed S/N)")
    for f, (name, unit, values) in taguchi.FACTORS.items():
        cells = "  ".join(f"{values[k - 1]:g} {unit}: {result['level_means'][f][k]:.3f}"
                          + (f" ({result['level_means_printed'][f][k]:.3f})" if result['level_means_printed'] else "")
                          for k in (1, 2, 3))
        print(f"  {f} {name:14s} {cells}   share {result['shares_percent'][f]:.1f} %")
    print(f"  error (column D) share {result['shares_percent']['error']:.1f} %")
    fmt = lambda o: ", ".join(f"{f}{o[f]}" for f in "ABC")
    print(f"optimum from the data: {fmt(result['optimum'])}; from the printed S/N: "
          f"{fmt(result['optimum_printed']) if result['optimum_printed'] else '-'}; thesis: {fmt(result['thesis_optimum'])}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report.plot_taguchi(result, out / "taguchi.png")
    print(f"figure: {out / 'taguchi.png'}")
    return 0
