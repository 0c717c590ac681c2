# Bench configuration for the real unit (thesis Fig. 2.8: sbRIO + three EPOS2 70/10 on CAN).
# `ropeclean bench --config hardware/bench.yaml [--emulate]` reads it; units SI unless named.
interface: virtual          # any python-can interface: socketcan, pcan, kvaser, ixxat, virtual
channel: ropeclean          # e.g. can0 (socketcan) or PCAN_USBBUS1 (pcan)
bitrate: 1000000
control_rate: 500.0         # Hz: SYNC and control period
drives:
  object_dictionary: hardware/epos2_70_10.eds   # or the maker's EDS
  screw_nodes: [1, 2]       # left (side 1), right (side 2) ball screws, EPOS2 Position Mode
  brush_node: 3             # brush motor, EPOS2 Velocity Mode
  heartbeat_ms: 50          # producer heartbeat asked of each drive
  heartbeat_timeout_factor: 3.0
  sdo_timeout: 0.3          # s
  encoder_pulses: 500       # per motor revolution (x4 quadrature counts)
  gear_ratio: 4.8           # motor revolutions per ball-screw revolution
  lead: 0.01                # m per ball-screw revolution (models/geometry.yaml)
  brush_gear_ratio: 10.0    # motor revolutions per brush revolution
load_cells:
  source: analog            # analog: EPOS2 analog input 1 of each screw drive; sensor_node: DBC frames
  gain: [0.0392, 0.0392]    # N per mV (DBCM20, 196 N at 5 V through its amplifier)
  tare: false               # true: zero the bias at start (the unit must be off the wall)
  offset_mv: [35.0, -20.0]  # bias measured once, used when tare is false
  capacity: 196.0           # N
sensor_node:
  dbc: hardware/sensors.dbc
ir:
  # SHARP GP2Y0A21: distance = k / (V - v0), per-sensor calibration (k in m V, v0 in V)
  k: [0.2786, 0.2786, 0.2786, 0.2786]
  v0: [0.10, 0.10, 0.10, 0.10]
  valid_range: [0.10, 0.80]
limits:
  force_factor: 2.0         # force limit = force_factor x F_ref, never above the load cell's capacity
  ir_obstacle: 0.11         # m: an IR reading below this means an obstacle (inside the valid range)
  stale_timeout: 0.02       # s without a fresh sample -> safe state
  max_nut_speed: 0.1        # m/s
