"""Parts every simulated station shares: brush, load cells, IR sensors, monitor, port export."""

from __future__ import annotations

import numpy as np
from pydrake.systems.primitives import PassThrough

from ..brush import BrushEccentricity
from ..sensors import IrSensors, add_load_cells
from .monitor import StationMonitor, nut_travel


def add_brush(builder, config, period: float):
    """Export ``brush.speed_command``; return the per-side displacement port, or None if inactive."""
    if config.brush.active:
        brush = builder.AddNamedSystem("brush", BrushEccentricity(config.brush, period))
        builder.ExportInput(brush.get_input_port(0), "brush.speed_command")
        return brush.get_output_port(0)
    sink = builder.AddNamedSystem("brush_speed", PassThrough(1))
    builder.ExportInput(sink.get_input_port(), "brush.speed_command")
    return None


def export_sensor_ports(builder, config, geom, *, position, velocity, true_force, ir_input):
    """Load cells, IR sensors and the monitor, and the contract's output ports.

    ``position``/``velocity``: nut position and velocity ports; ``true_force``: noiseless contact
    force; ``ir_input``: port with [x1, x2, wall_face_1, wall_face_2].
    """
    measured = add_load_cells(builder, true_force, config.load_cell, config.control_period,
                              initial_force=np.full(2, config.initial_force))
    ir = builder.AddNamedSystem("ir_sensors", IrSensors(config.ir))
    builder.Connect(ir_input, ir.get_input_port(0))
    monitor = builder.AddNamedSystem("monitor", StationMonitor(
        nut_travel(geom), config.load_cell.capacity, config.monitor_period))
    builder.Connect(position, monitor.get_input_port(0))
    builder.Connect(measured, monitor.get_input_port(1))
    builder.ExportOutput(position, "ball_screw.position_measured")
    builder.ExportOutput(velocity, "ball_screw.velocity_measured")
    builder.ExportOutput(measured, "load_cell.force_measured")
    builder.ExportOutput(ir.get_output_port(0), "ir.distance_measured")
    builder.ExportOutput(monitor.get_output_port(0), "station.status")
    builder.ExportOutput(true_force, "sim.true_contact_force")


def wall_map(geom) -> np.ndarray:
    """Per-side wall displacement toward the unit from [offset (m), angle (rad)]: w_i = u +- d phi.

    The wall angle is applied as a differential displacement of the two segments (small-angle:
    d phi vs d sin phi differs by 0.06 % at the thesis's 3.5 deg)."""
    return np.array([[1.0, geom.d], [1.0, -geom.d]])
