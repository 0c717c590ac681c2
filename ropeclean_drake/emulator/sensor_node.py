"""The emulated bench's sensor node: the IR sensors' and (optionally) the load cells' frames of the
DBC, sent with the drives' answers to each SYNC."""

from __future__ import annotations

import numpy as np

from ..hardware.scaling import ir_volts
from ..physics.sensors import ir_distances


def send_sensor_node(emulator, at):
    """The sensor node's frames of this SYNC: the IR voltages every ``ir_every`` SYNCs (an injected
    obstacle in front of sensor 1), and the load cells when they go through the node."""
    if emulator.sync_count % max(1, emulator.bench.sensor_node.ir_every) == 0:
        x1, x2, f1, f2 = emulator.pose_and_wall
        dist = ir_distances(emulator.ir_mounts, x1, x2, (f1, f2))
        if emulator.faults.ir_obstacle is not None:
            dist[0] = emulator.faults.ir_obstacle
        ir = emulator.bench.ir
        volts = np.clip(ir_volts(np.maximum(dist, 0.03), ir.k, ir.v0), 0.0, 5.0)
        frame = emulator.dbc.get_message_by_name("IrSensors")
        emulator._maybe(frame.frame_id, frame.encode({f"ir_{i + 1}": round(float(v), 3) for i, v in enumerate(volts)}),
                       at, delayable=False)
    if emulator.bench.load_cells.source == "sensor_node":
        cells = emulator.dbc.get_message_by_name("LoadCells")
        emulator._maybe(cells.frame_id, cells.encode({"force_1": float(np.clip(emulator.force[0], -327, 327)),
                                                     "force_2": float(np.clip(emulator.force[1], -327, 327))}), at)
