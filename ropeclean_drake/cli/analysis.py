"""``ropeclean analyse``: the linearised-loop analysis (Sec. 4.1.2-4.2.1.5)."""

from __future__ import annotations

from pathlib import Path


def verdict_lines(gains, ke: float, cutoffs=(), kind: str = "butterworth", dob=None, certified=None,
                  reasons=()) -> list[str]:
    """One verdict: Lambda(s), the loop with Pn (margins where they are read), the largest cut-off
    the whole-loop test certifies per Q kind, whether the design's cut-off (``dob``, default
    ``DobConfig()``) and each of ``cutoffs`` (Hz, Q of ``kind``) pass, and the band certificates
    when ``certified`` is given; ``reasons`` (what failed over the band, a predicted ripple beyond the
    supervisor's margin) close the overall line."""
    import math

    from ..model import loops
    from ..control import DobConfig

    lam = loops.check_gains(gains, ke)
    loop = loops.check_loop(gains)
    m = loop["margins"]
    default = dob or DobConfig()
    lines = ["", "VERDICT",
             f"  Lambda(s) (4.14) at ke = {ke:g} N/m: {'stable' if lam['stable'] else 'UNSTABLE'}",
             f"  loop with Pn (4.23): {'stable' if loop['stable'] else 'UNSTABLE'}, zeta = {loop['zeta']:.2f}, "
             f"gain margin {m['gain_margin']:.3g} ({20 * math.log10(max(m['gain_margin'], 1e-12)):.1f} dB) "
             f"at the phase crossover {m['w_phase_crossover']:.3g} rad/s, phase margin {m['phase_margin_deg']:.1f} deg "
             f"at the gain crossover {m['w_gain_crossover']:.3g} rad/s"]
    for q_kind in ("butterworth", "binomial"):
        largest = loops.largest_stable_cutoff(gains, q_kind, key="WT")
        lines.append(f"  DOB, {q_kind}: whole loop (4.46) certified up to fc = {largest:.3g} Hz")
    ok = loops.robustness_at(gains, default)["WT_stable"]
    lines.append(f"  {'the design' if dob else 'default'}'s cut-off {default.cutoff_hz:g} Hz ({default.kind}): "
                 f"{'passes' if ok else 'FAILS'} (4.46)")
    if certified is not None:
        lines.append(f"  over the plant band (4.23): {'certified' if certified else 'NOT certified'}")
    if len(cutoffs):
        rows = loops.robust_stability(list(cutoffs), gains, kind)
        lines.append(f"  requested cut-offs ({kind}): " + ", ".join(
            f"{r['fc_hz']:g} Hz {'passes' if r['WT_stable'] else 'FAILS'}" for r in rows))
    lines.append(f"  overall: {overall_verdict(lam['stable'] and loop['stable'], certified, reasons)}"
                 f"{'' if ok or not (lam['stable'] and loop['stable']) else ' (DOB modes warn at the default cut-off)'}")
    return lines


def overall_verdict(stable: bool, certified=None, reasons=()) -> str:
    """``REFUSED by make_controller`` (the loop with Pn or Lambda(s) unstable; ``analyse`` exits 1),
    ``usable, but NOT certified over the plant band: <reasons>`` (stable at Pn, not over the band of
    (4.23), or a predicted ripple the supervisor would stop), or ``usable``."""
    if not stable:
        return "REFUSED by make_controller"
    if certified is False or reasons:
        return "usable, but NOT certified over the plant band" + (": " + "; ".join(reasons) if reasons else "")
    return "usable"


def print_certificates(gains, dob, speeds: str = "") -> list[str]:
    """The robust-design certificates over the band (``analysis.robust_design``) at the design's Q
    (of the brush stage of ``speeds``, when the design has stages); returns what fails (empty when
    certified)."""
    from ..analysis.robust_design import Requirements, certificates
    req = Requirements()
    c = certificates(gains, dob, req=req)
    print(f"\nCertificates over the band of (4.23){speeds}, DOB {dob.kind} {dob.cutoff_hz:g} Hz: a0 x {req.a0_scale}, "
          f"b1 x {req.b1_scale}, ke x {req.ke_scale}")
    print(f"  Lambda(s) Hurwitz over the ke range: {'yes' if c['lambda_hurwitz'] else 'NO'}")
    print(f"  loop stable with every plant of the band: {c['band_plants'] - c['band_unstable']} of {c['band_plants']}")
    print(f"  min gain margin {c['min_gain_margin_db']:.1f} dB (>= {req.gain_margin_db:g}), min phase margin "
          f"{c['min_phase_margin_deg']:.1f} deg (>= {req.phase_margin_deg:g}), through the DOB")
    print(f"  ||W2 T'||_inf away from DC {c['wt_inf']:.3f} (< {req.wt_max:g}); nut speed on the 30 mm sines "
          f"{c['nut_speed']:.3f} m/s (<= {req.max_nut_speed:g})")
    print(f"  certified: {'yes' if c['ok'] else 'no'}")
    fails = [(not c["lambda_hurwitz"], "Lambda(s) not Hurwitz over the ke range"),
             (c["band_unstable"] > 0, f"{c['band_unstable']} of {c['band_plants']} plants of the band unstable"),
             (c["min_gain_margin_db"] < req.gain_margin_db, f"gain margin {c['min_gain_margin_db']:.1f} dB < {req.gain_margin_db:g}"),
             (c["min_phase_margin_deg"] < req.phase_margin_deg,
              f"phase margin {c['min_phase_margin_deg']:.1f} deg < {req.phase_margin_deg:g}"),
             (not c["wt_inf"] < req.wt_max, f"||W2 T'|| {c['wt_inf']:.3f} >= {req.wt_max:g}"),
             (c["nut_speed"] > req.max_nut_speed, f"nut speed {c['nut_speed']:.3f} m/s > {req.max_nut_speed:g}")]
    reasons = [text + speeds for bad, text in fails if bad]
    if not c["ok"] and not reasons:
        reasons = ["a certificate fails" + speeds]
    return reasons


def print_disturbance_response(design) -> list[str]:
    """The worst force ripple and nut speed over the band on the 0.4 Hz, 30 mm wall with the
    brush's largest drawn eccentricity at 100-300 rpm (``analysis.disturbance_response``), each
    brush stage of the design over its own speeds; returns the cases whose ripple exceeds the
    supervisor's force margin."""
    from ..analysis.disturbance_response import BRUSH_HZ, LOOP_DELAY, band_response
    from ..analysis.robust_design import Requirements, band_plants, nut_ratio
    from ..physics.brush import BRUSH_PRESETS_M
    from ..control.brush_schedule import stage_ranges
    from ..montecarlo import load_distributions
    from ..safety import SafetyConfig
    eccentricity = BRUSH_PRESETS_M["general"] * load_distributions("default").brush_amplitude_scale[1]
    safety = SafetyConfig()
    plants = [p[:3] for p in band_plants(Requirements())]
    print(f"\nPredicted over the band (linear loop, {LOOP_DELAY * 1e3:g} ms delay): 30 mm at 0.4 Hz plus a "
          f"{eccentricity * 1e3:.1f} mm brush at {BRUSH_HZ[0] * 60:.0f}-{BRUSH_HZ[1] * 60:.0f} rpm, peaks added")
    margin = safety.force_limit - safety.force_reference
    cases = [(lo, hi, dob, mode, smc) for lo, hi, dob, stage_smc in stage_ranges(design, BRUSH_HZ[0] * 60, BRUSH_HZ[1] * 60)
             for mode, smc in (("ftic+dob", None), ("ftic+dob+smc", stage_smc))]
    beyond = []
    for lo, hi, dob, mode, smc in cases:
        r = band_response(design.impedance_gains(), dob, plants, smc,
                          eccentricity=eccentricity, brush_hz=(lo / 60, hi / 60), nut_ratio=nut_ratio())
        print(f"  {lo:3.0f}-{hi:3.0f} rpm {mode:13s} force ripple {r['force']:7.1f} N (the supervisor's margin {margin:g} N) "
              f"at a0, b1, ke x {tuple(round(v, 2) for v in r['force_plant'])}; nut speed {r['speed']:.3f} m/s "
              f"(limit {safety.max_nut_speed:g})")
        if r["force"] > margin:
            beyond.append(f"predicted ripple {r['force']:.0f} N with {mode} at {lo:.0f}-{hi:.0f} rpm > the supervisor's "
                          f"{margin:g} N margin")
    return beyond


def _threshold(value: float) -> str:
    """A gain threshold of ``rootlocus.stability_threshold``: NaN means unstable already."""
    import math
    return "unstable now" if math.isnan(value) else f"{value:.4g}"


def cmd_analyse(args) -> int:
    import numpy as np

    from .. import report
    from ..analysis import crosscheck, rootlocus
    from ..model import loops
    from ..model.dob import DobConfig
    from ..control import PRESETS, ImpedanceGains

    from ..config import load_dataclass
    from ..control import ControllerConfig
    from ..control.designs import controller_overrides
    design = load_dataclass(ControllerConfig, {**controller_overrides(args.gains), "allow_unstable_gains": True},
                            "controller")
    gains = ImpedanceGains.load(design.gains)
    tuned = PRESETS["thesis-tuned"]
    ke = args.ke
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"gains {args.gains}: thesis units {gains.in_thesis_units()}")
    print("\nStability of Lambda(s), Eq. (4.14), against the contact stiffness ke")
    print(f"{'ke (N/m)':>10s} {'Routh':>8s} {'RHP':>4s} {'max Re(root)':>13s} {'(4.15) holds':>13s}")
    for k in sorted(set([1.0, 10.0, 100.0, 1e3, ke, 1e4, 1e5, 1e6, 1e7])):
        v = loops.check_gains(gains, k)
        print(f"{k:10.4g} {'stable' if v['stable'] else 'UNSTABLE':>8s} {v['routh']['sign_changes']:4d} "
              f"{max(v['roots'].real):13.4g} {str(v['thesis_condition']):>13s}")
    fv = loops.final_values(gains, ke)
    print(f"\nFinal value of E_f (Eq. 4.16): wall step {fv['wall_step']:.3g}, reference step {fv['reference_step']:.3g}")
    print(f"\nGain at which the loop loses stability (others fixed), ke = {ke:g} N/m")
    print(f"{'gain':>6s} {'now':>8s} {'Lambda (ideal)':>15s} {'with Pn':>10s}")
    for name in rootlocus.GAIN_NAMES:
        print(f"{name:>6s} {getattr(gains, name):8.4g} {_threshold(rootlocus.stability_threshold(gains, name, ke, 'ideal')):>15s} "
              f"{_threshold(rootlocus.stability_threshold(gains, name, ke, 'plant')):>10s}")
    start = PRESETS["thesis-initial"]
    print(f"thesis (Sec. 4.1.3, from ki=5, kd=0.01, kp=5, eta=5): unstable for ki > ~200; ours: ki > "
          f"{rootlocus.stability_threshold(start, 'ki', ke, 'ideal'):.4g} (Lambda), "
          f"{rootlocus.stability_threshold(start, 'ki', ke, 'plant'):.4g} (with Pn)")
    for label, g in (("these gains", gains), ("thesis-tuned", tuned)):
        for loop in ("ideal", "plant"):
            d = rootlocus.dominant_damping(g, ke, loop)
            print(f"dominant poles, {label}, {loop:5s}: zeta = {d['zeta']:.3f}, wn = {d['wn']:.3f} rad/s, "
                  f"overshoot {d['overshoot_percent']:.1f} %")
    print("thesis's tuning target: zeta = 0.5, overshoot <= 25 %")
    m = loops.margins(gains)
    print(f"\nMargins of L = Pn C': gain margin {m['gain_margin']:.3g} ({20 * np.log10(m['gain_margin']):.1f} dB) at "
          f"{m['w_phase_crossover']:.3g} rad/s, phase margin {m['phase_margin_deg']:.1f} deg at {m['w_gain_crossover']:.3g} rad/s")
    print("\nRobust stability (small gain), W2 of Eq. (4.27); 'away' = peak over w >= 0.1 rad/s")
    print(f"{'kind':>12s} {'fc Hz':>6s} {'|W2Q| all':>10s} {'away':>7s} {'ok':>4s} {'|W2T1| all':>11s} {'away':>7s} {'ok':>4s}")
    for kind in ("butterworth", "binomial"):
        for r in loops.robust_stability(args.cutoff, gains, kind):
            print(f"{kind:>12s} {r['fc_hz']:6.2f} {r['WQ_whole']:10.3f} {r['WQ_away']:7.3f} {'yes' if r['WQ_stable'] else 'no':>4s} "
                  f"{r['WT_whole']:11.3f} {r['WT_away']:7.3f} {'yes' if r['WT_stable'] else 'no':>4s}")
        print(f"{kind:>12s} largest stable cut-off: DOB alone {loops.largest_stable_cutoff(None, kind):.3g} Hz, "
              f"whole loop {loops.largest_stable_cutoff(gains, kind, key='WT'):.3g} Hz")
    print("note: W2(0) Q(0) = 1 exactly, so the whole-axis norm never falls strictly below 1;"
          " the thesis's 1-2 Hz vs >= 3 Hz verdict concerns the peak away from DC")
    f = np.logspace(-2, 1, 31)
    err = max(np.max(np.abs(np.abs(crosscheck.drake_response(gains, f, dob))
                              / np.abs(loops.closed_loop_from_reference(gains, dob)(2j * np.pi * f)) - 1))
              for dob in (None, DobConfig(cutoff_hz=args.cutoff[0])))
    print(f"\nDrake Linearize of station + controller vs analytic F/F_ref, 0.01-10 Hz: max |mag ratio - 1| = {err:.2e}")
    from ..control.brush_schedule import stage_ranges
    stages = stage_ranges(design, 0.0, float("inf"))
    reasons = [r for lo, hi, dob, _ in stages
               for r in print_certificates(gains, dob, f", brush {lo:g}-{hi:g} rpm" if len(stages) > 1 else "")]
    certified = not reasons
    reasons += print_disturbance_response(design)
    for line in verdict_lines(gains, ke, args.cutoff, dob=design.dob, certified=certified, reasons=reasons):
        print(line)
    report.plot_root_loci(gains, ke, out / "root_locus.png")
    report.plot_bode(gains, args.cutoff, out / "bode.png")
    report.plot_robust(gains, args.cutoff, out / "robust_stability.png")
    print(f"figures: {out}/root_locus.png, bode.png, robust_stability.png")
    return 0 if loops.check_gains(gains, ke)["stable"] and loops.check_loop(gains)["stable"] else 1
