"""``ropeclean``: command-line entry points (each sub-command has ``--help``).

The commands live by concept: ``simulation`` (compare, simulate, scenarios), ``data`` (sysid,
spectrum, taguchi), ``analysis`` (analyse), ``bench``; this module holds the parser and ``main``.
"""

from __future__ import annotations

import argparse
import os
import sys

# The simulations multiply matrices of a few rows: OpenBLAS's worker threads only spin, and on a
# 2-core machine they take CPU from the parallel runs (6 % of a `compare` worker's samples were in
# `blas_thread_server`). Set before numpy is first imported; an explicit setting wins.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

from ..model.units import CONTACT_STIFFNESS
from ..station.config import SIMULATED_KINDS
from .analysis import cmd_analyse
from .calibrate import add_calibrate_parser
from .bench import cmd_bench, cmd_emulate_bench, cmd_report
from .data import cmd_spectrum, cmd_sysid, cmd_taguchi
from .reproduce import add_reproduce_parser
from .robust import add_montecarlo_parser, add_tune_parser
from .simulation import MODES, cmd_compare, cmd_presets, cmd_scenarios, cmd_simulate


def positive_hz(text: str) -> float:
    """An argparse type: a frequency in Hz, positive and finite (checked before anything runs)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"a cut-off must be a positive frequency in Hz, got {text}")
    return value


def add_panel_arguments(parser) -> None:
    """``--panel`` and ``--panel-port``: the live front panel in a browser (``realtime.panel``)."""
    parser.add_argument("--panel", action="store_true", help="serve the live front panel on 127.0.0.1 (force, "
                        "nuts, IR, drives, supervisor, deadline misses; a Stop button that needs the token printed "
                        "in the console); the page's process follows the log, so the loop does not wait for it")
    parser.add_argument("--panel-port", type=int, default=0, help="the panel's port (default: any free one)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ropeclean", description=(
        "Force-tracking impedance control with a disturbance observer for a facade-cleaning robot "
        "(Drake). Sub-commands run the thesis's scenarios and experiments."))
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("compare", help="every thesis scenario x controller mode, our numbers beside the thesis's",
                       description="Runs every scenario of Ch. 5 with FTIC, FTIC+DOB and FTIC+DOB+SMC, prints "
                                   "the thesis-style table (max-min, STD, STD reduction against FTIC) with the "
                                   "thesis's numbers beside ours, and writes compare.csv, one force-vs-time figure "
                                   "per scenario and comparison.png into --out.")
    p.add_argument("--plant", choices=SIMULATED_KINDS, default="multibody",
                   help="station to run on (default multibody; linear is the fast identified plant)")
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES), help="controller modes")
    p.add_argument("--scenarios", nargs="+", help="scenario names (default: all with thesis numbers; "
                   "see `ropeclean scenarios`)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel processes (default: cores)")
    p.add_argument("--out", default="results", help="output folder (default results/)")
    p.add_argument("--thesis-modes-only", action="store_true",
                   help="skip modes the thesis did not report for a scenario (Tables 5.11-5.12)")
    p.add_argument("--robust", nargs="?", const="robust", default=None, metavar="DESIGN",
                   help="also run the DOB modes with a controller design (default: the packaged robust design of "
                        "`ropeclean tune`, control/designs/robust.yaml): columns 'STD robust' and 'max-min'")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_compare)

    add_reproduce_parser(sub)
    add_montecarlo_parser(sub, MODES, SIMULATED_KINDS)
    add_tune_parser(sub, SIMULATED_KINDS)
    add_calibrate_parser(sub, SIMULATED_KINDS)

    p = sub.add_parser("simulate", help="run one scenario with one mode and draw it")
    p.add_argument("scenario", help="scenario name or YAML file")
    p.add_argument("--mode", choices=MODES, default="ftic+dob+smc", help="controller mode")
    p.add_argument("--plant", choices=SIMULATED_KINDS, default="multibody",
                   help="station: the multibody plant, or the fast linear identified one")
    p.add_argument("--out", default="results", help="folder of the figure")
    p.add_argument("--meshcat", action="store_true", help="watch it live in Drake's Meshcat (localhost), at real "
                   "time; the page keeps serving after the run until Ctrl-C (see --no-wait)")
    p.add_argument("--no-wait", action="store_true", help="with --meshcat: exit when the run ends")
    add_panel_arguments(p)
    p.add_argument("--pace", type=float, default=1.0, help="with --panel or --meshcat: times real time (0.5: half "
                   "speed; 2: twice as fast); with --panel the bench's log goes to OUT/<scenario>_<mode>_<plant>_log.csv")
    p.add_argument("--html", metavar="FILE", help="record the Meshcat animation into a standalone HTML file "
                   "(runs as fast as the simulation allows; prints the file's path)")
    p.add_argument("--supervised", action="store_true", help="with the safety supervisor between controller and station")
    p.add_argument("--gains", help="gain preset (thesis-sim, thesis-tuned, thesis-initial) or YAML file; "
                   "default: the scenario's")
    p.add_argument("--cutoff", type=positive_hz, help="DOB Q-filter cut-off, Hz (default 1.3; tau = 1/(2 pi fc))")
    p.add_argument("--q-kind", choices=("butterworth", "binomial"), help="DOB Q-filter coefficients (default butterworth)")
    p.add_argument("--csv", metavar="FILE", help="write the time series (SI units) to FILE")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("analyse", help="stability, root locus, margins and DOB robust stability of the loops",
                       description="Linearised-loop analysis of Sec. 4.1.2-4.2.1.5: Routh-Hurwitz of Lambda(s) "
                                   "against ke with the thesis's sufficient condition, final values, gain "
                                   "thresholds and dominant damping, margins of Pn C', small-gain robust "
                                   "stability of the DOB against the Q-filter cut-off, and a Drake "
                                   "linearisation cross-check; writes root_locus.png, bode.png and "
                                   "robust_stability.png. Ends with one verdict: REFUSED (exit code 1) when "
                                   "Lambda(s) or the loop with Pn is unstable, else usable (exit code 0), "
                                   "'but NOT certified over the plant band' where the band's certificate fails.")
    p.add_argument("--gains", default="thesis-sim", help="preset (thesis-sim, thesis-tuned, thesis-initial), a "
                   "controller design (robust, or a controller YAML with gains and dob: its Q is certified), or a "
                   "YAML file giving all of M, B, k0, kp, kd, ki, eta (SI) or M, B, K, ... with 'units: thesis'")
    p.add_argument("--ke", type=float, default=CONTACT_STIFFNESS,
                   help=f"contact stiffness, N/m (default {CONTACT_STIFFNESS:g} = 2.29 N/mm, Eq. 4.23)")
    p.add_argument("--cutoff", type=positive_hz, nargs="+", default=[0.5, 1.0, 2.0, 3.0, 5.0], help="Q-filter cut-offs, Hz")
    p.add_argument("--out", default="results/analysis", help="folder of the figures")
    p.set_defaults(func=cmd_analyse)

    p = sub.add_parser("bench", help="run the controller on the hardware station (real or --emulate) in real time",
                       description="Runs a scenario's force reference and brush speed through the controller "
                                   "and the hardware station: EPOS2 drives, load cells and IR sensors on CAN as "
                                   "configured in the bench YAML, or an emulated bench on a virtual bus "
                                   "(--emulate). Logs every sample to CSV, counts deadline misses, and on the end, "
                                   "Ctrl-C, SIGTERM, an error or a fault retracts the unit and disables the drives. Exit codes: 0 "
                                   "completed, 1 error, 2 bad configuration, 3 interrupted, 4 drive or bus fault, "
                                   "5 the safety supervisor took over, 6 the bench did not answer, 7 this host "
                                   "cannot hold the control rate (checked at the start pose before the run, and "
                                   "while it runs: after 0.25 s, more than 5 periods behind and falling further).")
    p.add_argument("--config", default="hardware/bench.yaml", help="bench YAML (default: %(default)s)")
    p.add_argument("--emulate", action="store_true", help="emulated bench (no hardware needed)")
    p.add_argument("--scenario", default="sim_sine_0.1hz_30mm", help="scenario (its wall motion drives the "
                   "emulated bench; on a real bench only its force reference and brush speed are used; "
                   "default: %(default)s)")
    p.add_argument("--mode", choices=MODES, default="ftic+dob", help="controller (default: %(default)s)")
    p.add_argument("--gains", help="a gain preset (thesis-tuned, ...), a controller design (robust: its brush stage "
                   "is chosen by the scenario's brush speed) or a controller YAML (default: the scenario's gains); "
                   "the bench's period and nut-speed limit still apply")
    p.add_argument("--duration", type=float, default=None, help="s (default: the scenario's)")
    p.add_argument("--rate", type=float, default=None, help="control rate, Hz (default: the bench's)")
    p.add_argument("--fast", action="store_true", help="emulated only: as fast as possible, not real time")
    p.add_argument("--log", default="results/bench_log.csv", help="CSV log (default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="do not print the bring-up's steps as they start")
    add_panel_arguments(p)
    p.add_argument("--reset-faults", action="store_true", help="the operator's action after a fault or a quick "
                   "stop: clear it on every drive (fault-reset edge, then disable voltage) and exit; drives that "
                   "faulted or quick-stopped are never re-enabled automatically")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("report", help="a bench or simulation log as one self-contained HTML page",
                       description="Turns a bench log (ropeclean bench --log) or a simulation time series "
                                   "(ropeclean simulate --csv) into one HTML page with the front panel's plots "
                                   "(force against the reference, nuts within their travel, IR distances, "
                                   "lateness), the run's settings, its stop reason, events, drives and metrics. "
                                   "Every script is inline: the page opens offline.")
    p.add_argument("log", nargs="?", help="the log's CSV")
    p.add_argument("--sample", action="store_true", help="report the packaged sample: an emulated bench run of 8 s")
    p.add_argument("--out", default="results/report", help="folder of the page, named after the log")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("emulate-bench", help="serve an emulated bench in its own process (drives on their own clock)",
                       description="Runs the adversarial emulated bench (three EPOS2 and the sensor node, the bus "
                                   "modelled) on the bench YAML's interface and channel, which must cross processes "
                                   "(udp_multicast), so that `ropeclean bench --config` talks to it as to real drives "
                                   "and killing the bench's process is a real loss of the master.")
    p.add_argument("--config", default="hardware/bench.yaml", help="bench YAML (its interface must cross processes)")
    p.add_argument("--scenario", default="sim_sine_0.1hz_30mm", help="its wall motion")
    p.add_argument("--duration", type=float, default=3600.0, help="s to serve (default: an hour, or until SIGTERM)")
    p.add_argument("--summary", default=None, help="write what the drives did as JSON here at exit")
    p.set_defaults(func=cmd_emulate_bench)

    p = sub.add_parser("scenarios", help="list the packaged scenarios")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("presets", help="the gain presets and packaged controller designs, with their values",
                       description="Prints every gain preset (thesis units and SI) and every packaged controller "
                                   "design (its gains, DOB and SMC settings, brush stages): the names --gains takes.")
    p.set_defaults(func=cmd_presets)

    p = sub.add_parser("sysid", help="frequency-response identification (Sec. 4.2.1.1) on a station or a bench log",
                       description="Runs the 8 mm sine experiment on a simulated station (or reads a bench log "
                                   "CSV with time, command_1, force_1[, command_2, force_2]), prints gain and "
                                   "phase against Pn, fits a two-pole-one-zero model and places it in the band "
                                   "of Eq. (4.23); writes sysid.png.")
    p.add_argument("--station", default="multibody", help="multibody, linear, or a bench log CSV")
    p.add_argument("--freqs", nargs="+", type=float, default=None, help="Hz (default 0.1 0.2 0.4 0.7 1.0 1.5)")
    p.add_argument("--amplitude", type=float, default=0.008, help="m (default 8 mm)")
    p.add_argument("--delay", type=float, default=None, help="known pipeline delay to take out, s "
                   "(default 2.5 control steps for a station, 0 for a log)")
    p.add_argument("--thesis-family", action="store_true", help="fit with a1 and b0 fixed at the thesis's values")
    p.add_argument("--spread", action="store_true", help="also identify at both stroke ends: bands and W2 (4.26)")
    p.add_argument("--out", default="results/sysid", help="folder of the figure")
    p.set_defaults(func=cmd_sysid)

    p = sub.add_parser("spectrum", help="spectrum of a platform-wall distance log (Sec. 5.1.1)")
    p.add_argument("log", help="CSV with a time and a distance column")
    p.add_argument("--generate", action="store_true", help="first write a synthetic climbing log to LOG")
    p.add_argument("--duration", type=float, default=120.0, help="s, with --generate")
    p.add_argument("--time-column", default="time", help="the log's time column, s")
    p.add_argument("--value-column", default="distance", help="the log's distance column, m")
    p.add_argument("--window", default="hann", help="hann (default), hamming, blackman, none")
    p.add_argument("--detrend", default="linear", choices=("linear", "constant", "none"))
    p.add_argument("--peaks", type=int, default=3, help="spectral peaks to report")
    p.add_argument("--out", default="results/spectrum", help="folder of the figure")
    p.set_defaults(func=cmd_spectrum)

    p = sub.add_parser("taguchi", help="Taguchi analysis of Table 2.2 (or your data)")
    p.add_argument("data", nargs="?", default=None, help="CSV with run, A, B, C, after_1, after_2 (default: Table 2.2)")
    p.add_argument("--out", default="results/taguchi", help="folder of the figures and tables")
    p.set_defaults(func=cmd_taguchi)
    for command in sub.choices.values():
        _show_defaults(command)
    return parser


def _show_defaults(parser: argparse.ArgumentParser) -> None:
    """Append "(default: X)" to each option's help that does not state its default already."""
    for action in parser._actions:
        value = action.default
        if (not action.option_strings or action.help == argparse.SUPPRESS or value in (None, False, argparse.SUPPRESS)
                or "default" in (action.help or "")):
            continue
        shown = " ".join(map(str, value)) if isinstance(value, (list, tuple)) else str(value)
        action.help = ((action.help or "") + f" (default: {shown})").lstrip().replace("%", "%%")


def _sysid_argument_problem(args):
    """Why the sysid arguments cannot give a fit, checked before any experiment runs (or None)."""
    import math
    if not (math.isfinite(args.amplitude) and args.amplitude > 0):
        return f"--amplitude must be a positive distance in m, got {args.amplitude:g}"
    freqs = sorted(set(args.freqs))
    if any(not (math.isfinite(f) and f > 0) for f in freqs):
        return f"--freqs must be positive frequencies in Hz, got {args.freqs}"
    need = 1 if args.thesis_family else 2
    if len(freqs) < need:
        return (f"--freqs needs at least {need} distinct frequencies for "
                f"{'the two-parameter family' if args.thesis_family else 'the four coefficients b1, b0, a1, a0'}, "
                f"got {len(freqs)}")
    return None


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "command", None) == "sysid":
        args.freqs_given = args.freqs is not None
        if args.freqs is None:
            args.freqs = [0.1, 0.2, 0.4, 0.7, 1.0, 1.5]
        problem = _sysid_argument_problem(args)
        if problem:
            print(f"ropeclean sysid: error: {problem}", file=sys.stderr)
            return 2
    if getattr(args, "command", None) == "taguchi" and args.data is None:
        from ..analysis.taguchi import TABLE_2_2
        args.data = TABLE_2_2
    try:
        code = args.func(args)
        sys.stdout.flush()   # a closed pipe shows here, not at the interpreter's exit
        return code
    except BrokenPipeError:   # the reader went away (`ropeclean scenarios | head`): stop quietly, as cat does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except (ValueError, FileNotFoundError, OSError) as err:
        print(f"ropeclean: error: {err}", file=sys.stderr)
        return 2

