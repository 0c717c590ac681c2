# Bench configuration for the real unit (thesis Fig. 2.8: sbRIO + three EPOS2 70/10 on CAN).
# `ropeclean bench --config hardware/bench.yaml [--emulate]` reads it; units SI unless named.
interface: virtual          # any python-can interface: socketcan, pcan, kvaser, ixxat, virtual
channel: ropeclean          # e.g. can0 (socketcan) or PCAN_USBBUS1 (pcan)
bitrate: 1000000
control_rate: 500.0         # Hz: SYNC and control period
pipelined: true             # each cycle takes the TPDOs of the last SYNC, then sends set-points and the next SYNC:
                            # the bus round trip (~1 ms here) overlaps the controller, for one period more delay
drives:
  object_dictionary: hardware/epos2_70_10.eds   # or the maker's EDS
  screw_nodes: [1, 2]       # left (side 1), right (side 2) ball screws, EPOS2 Position Mode
  brush_node: 3             # brush motor, EPOS2 Velocity Mode
  heartbeat_ms: 50          # producer heartbeat asked of each drive
  heartbeat_timeout_factor: 3.0
  master_node_id: 127       # the master's own heartbeat (0x700 + 127) goes out every master_heartbeat_ms
  master_heartbeat_ms: 20
  consumer_heartbeat_ms: 100  # 0x1016: a drive that misses the master this long quick-stops (0x6007 = 3)
  sdo_timeout: 0.3          # s
  encoder_pulses: 500       # per motor revolution (x4 quadrature counts)
  gear_ratio: 4.8           # motor revolutions per ball-screw revolution
  lead: 0.01                # m per ball-screw revolution (models/geometry.yaml)
  brush_gear_ratio: 10.0    # motor revolutions per brush revolution
  following_error: 0.015    # m: 0x6065 window (2x the emulated servo's 6.9 mm at 0.1 m/s); beyond it the drive faults
  max_acceleration: 20.0    # m/s^2 of the nut: 0x60C5, and the quick-stop deceleration 0x6085
  brush_ramp: 0.5           # s from standstill to full brush speed (Profile Velocity Mode, 0x6083/0x6084)
  screw_efficiency: 0.9     # ball screw and gearhead: the force the current limit implies is checked against the load cells
  commissioned: false       # false: bring-up writes motor and sensor data (0x6402, 0x6410, 0x2210, 0x2070, 0x2071);
                            # true: it only reads them (and the regulator gains) and refuses a drive that differs
  serial_numbers: null      # e.g. {1: 0x1234, 2: 0x1235, 3: 0x1236}: 0x1018/4 of each node, so swapped node switches are refused
  motor:                    # 0x6402 and 0x6410; the thesis names no motor: a maxon RE 40 (24 V, brushed) is assumed
    type: brushed_dc        # 0x6402: brushed_dc (1), ec_sinusoidal (10, the drive's default), ec_block (11)
    continuous_current_ma: 1500
    output_current_ma: 2000 # 164 N at the nut (checked: at most the load cells' capacity; 11.5 A would push ~950 N)
    pole_pairs: 1
    max_speed_rpm: 12000
    torque_constant: 0.0302 # N m/A (RE 40, 24 V)
  regulators:               # 0x60F6/0x60F9/0x60FB as tuned in EPOS Studio: always read and logged; a value given is verified
    current_p: null
    current_i: null
    velocity_p: null
    velocity_i: null
    position_p: null
    position_i: null
    position_d: null
  identity:                 # 0x1018 must read these (the maker's EDS), or bring-up refuses
    vendor_id: 0xFB
    product_code: 0x64200000
  homing:                   # Homing Mode before any position is trusted
    method: 23              # 0x6098: home switch, positive speed; the switches sit at the retracted pose
    speed: 0.05             # m/s toward the switch
    zero_speed: 0.01        # m/s back onto its edge
    acceleration: 2.0       # m/s^2
    current_threshold_ma: 1500  # 0x2080, for current-threshold methods (-3, -4): at most output_current_ma
    offset: 0.0             # m moved off the switch (0x607C)
    position: 0.5531        # m the drive then reads (0x2081): both nuts at x1_min = 0.2 m, x2 = 0 (models/geometry.yaml)
    timeout: 6.0            # s
    switch_input: 4         # digital input the home switch is wired to (0x2070: the drive's default is input 4)
    switch_active: high     # high or low (0x2071/3 bit 2)
    encoder_polarity: normal  # normal or inverted (0x2210/4 bit 0)
    jog: 0.02               # m jogged away from the switch before homing; the encoder must follow the command's sign
    max_travel: 0.08        # m the search may run before bring-up stops it (a switch that never trips)
    end_stop_clearance: 0.063 # m from the switch's edge to the end stop: max_travel - jog must stay below it
load_cells:
  source: analog            # analog: EPOS2 analog input 1 of each screw drive; sensor_node: DBC frames
  gain: [0.0392, 0.0392]    # N per mV (DBCM20, 196 N at 5 V through its amplifier)
  tare: false               # true: zero the bias at start (the unit must be off the wall)
  offset_mv: [535.0, 480.0] # bias measured once, used when tare is false
  capacity: 196.0           # N
  analog_range_mv: [0.0, 5000.0]   # the EPOS2 70/10's analog inputs read 0..5 V: a reading at a rail is no reading
sensor_node:
  dbc: hardware/sensors.dbc # frame ids 0x190 / 0x290: the node's TPDOs as node 16, where no drive listens
  node_id: 16
  ir_every: 1               # SYNCs between IR frames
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
  max_error_frames: 5       # more error frames than this within error_window: communication fault
  error_window: 1.0         # s
  max_bus_load: 0.85        # worst-case share of the bus the cyclic PDOs may take; a faster rate is refused
