"""``ropeclean bench``: the controller on the hardware station, real or emulated.

Exit codes (``realtime.runner.EXIT_CODES``): 0 completed, 1 error during the run, 2 bad
configuration, 3 interrupted (Ctrl-C / SIGTERM), 4 drive or bus fault, 5 completed but the safety
supervisor took over, 6 the bench did not answer at bring-up, 7 the host cannot hold the control rate.
"""

from __future__ import annotations

import sys

from ..realtime.logfile import METRICS_FROM


def cmd_bench(args) -> int:
    import numpy as np

    from ..realtime.runner import run_bench
    if args.reset_faults:
        return reset_faults(args.config)
    from ..control.designs import controller_overrides
    panel = start_panel(args)
    if panel is False:
        return 2
    try:
        result = run_bench(args.config, args.scenario, args.mode, emulate=args.emulate, realtime=not args.fast,
                           duration=args.duration, log_path=args.log, control_rate=args.rate,
                           controller_overrides=controller_overrides(args.gains) if args.gains else None,
                           progress=None if args.quiet else lambda text: print(text, flush=True),
                           on_log=panel.follow if panel else None)
    finally:
        if panel:
            panel.close()
    if result.cause in ("unreachable", "slow"):
        print(f"ropeclean bench: {result.stopped_by.split(': ', 1)[1]} (log: {result.log})", file=sys.stderr)
        print(f"exit code {result.exit_code} ({result.cause})")
        return result.exit_code
    f = result.force[result.t >= METRICS_FROM]
    print(f"{result.rows} samples, {result.bench_time:.2f} s of bench time (of {result.duration:g} s planned) "
          f"in {result.wall_time:.1f} s; stopped by: {result.stopped_by}")
    for event in result.events:
        print(f"  event {event}")
    if len(f) and np.isfinite(f).any():
        print(f"force STD {np.nanstd(f):.3f} N, max-min {np.nanmax(f) - np.nanmin(f):.3f} N "
              f"(from t = {METRICS_FROM:g} s, {len(f)} samples)")
    else:
        print(f"force STD and max-min: none (they start at t = {METRICS_FROM:g} s; the run ended at "
              f"{result.bench_time:.2f} s)")
    if result.lateness.size:
        print(f"deadline misses {result.misses} ({100 * result.misses / result.lateness.size:.2f} %), "
              f"lateness p99 {1000 * np.percentile(result.lateness, 99):.2f} ms")
    print(f"log: {result.log}")
    print(f"exit code {result.exit_code} ({result.cause})")
    return result.exit_code


def cmd_report(args) -> int:
    """One self-contained HTML page of a bench or simulation log."""
    from ..realtime.run_report import SAMPLE_LOG, write_report
    if (args.log is None) == (not args.sample):
        print("ropeclean report: error: give a log's CSV, or --sample", file=sys.stderr)
        return 2
    page = write_report(SAMPLE_LOG if args.sample else args.log, args.out)
    print(f"report: {page.resolve()} (self-contained: it opens offline)")
    return 0


def start_panel(args):
    """With ``--panel``: the front panel started and its two addresses printed (None without it;
    False, the reason printed, when it cannot start)."""
    if not getattr(args, "panel", False):
        return None
    from ..realtime.panel import Panel, PanelError
    try:
        panel = Panel(port=args.panel_port, meshcat_url=getattr(args, "meshcat_url", None)).start()
    except PanelError as err:
        print(f"ropeclean: error: {err}", file=sys.stderr)
        return False
    print(f"front panel (read-only): {panel.url}", flush=True)
    print(f"front panel with the Stop: {panel.control_url}  (token: {panel.token})", flush=True)
    return panel


def reset_faults(config) -> int:
    """The operator's action: clear FAULT / QUICK STOP ACTIVE on every drive (nothing is enabled)."""
    import canopen

    from ..hardware.config import BenchConfig
    from ..hardware.epos2 import reset_faults as reset
    bench = BenchConfig.load(config)
    network = canopen.Network()
    try:
        network.connect(interface=bench.interface, channel=bench.channel, bitrate=bench.bitrate)
        for line in reset(bench, network):
            print(line)
    except Exception as err:  # noqa: BLE001 - one line for the operator
        print(f"ropeclean bench --reset-faults: {err}", file=sys.stderr)
        return 6
    finally:
        network.disconnect()
    return 0


def cmd_emulate_bench(args) -> int:
    """Serve an emulated bench on the bench YAML's interface and channel until SIGTERM or --duration."""
    from ..hardware.config import BenchConfig
    bench = BenchConfig.load(args.config)
    if bench.interface == "virtual":
        print("ropeclean emulate-bench: a virtual bus does not cross processes; use an interface such as "
              "udp_multicast (channel 239.74.163.2) in the bench YAML", file=sys.stderr)
        return 2
    summary = serve(bench, args.scenario, args.duration, args.summary,
                    ready=lambda: print(f"emulated bench on {bench.interface} {bench.channel}", flush=True))
    for node, drive in summary["drives"].items():
        print(f"node {node}: {drive['state']}" + (f", quick stop at {drive['quick_stop_at']:.4f} s"
                                                  if drive["quick_stop_at"] is not None else ""))
    return 0


def serve(bench, scenario: str, seconds: float, summary_path=None, ready=None) -> dict:
    """Run an emulated bench in this process on the bench's own interface and channel (e.g.
    ``udp_multicast``, which crosses processes), as drives on a real bus would be, for ``seconds``
    or until SIGTERM / Ctrl-C; write ``summary()`` as JSON to ``summary_path``."""
    import json
    import signal
    import threading
    from pathlib import Path

    from ..config import to_dict
    from ..physics.disturbances import Disturbance
    from ..emulator.bench import EmulatedBench
    from ..scenarios import load_scenario
    from ..physics.brush import BrushConfig
    from ..station import StationConfig
    scen = load_scenario(scenario)
    station = StationConfig(kind="linear", initial_force=scen.force_reference, brush=BrushConfig(preset=scen.brush))
    emulator = EmulatedBench(bench, station, Disturbance.from_data([to_dict(c) for c in scen.wall]), clock="wall",
                             interface=bench.interface, channel=bench.channel, auto_wall=True)
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *a: stop.set())
    if ready is not None:
        ready()
    try:
        stop.wait(seconds)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        summary = emulator.summary()
        emulator.close()
        if summary_path:
            Path(summary_path).write_text(json.dumps(summary, indent=1, default=str))
    return summary
