"""Parts every simulated station shares: brush, load cells, IR sensors, monitor, port export."""

from __future__ import annotations

import numpy as np
from pydrake.systems.primitives import ConstantVectorSource, Multiplexer, PassThrough

from ..physics.brush import brush_eccentricity
from ..physics.kinematics import nut_travel
from ..physics.sensors import (
    add_load_cells,
    ir_distances,
    ir_sensor_system,
    quantizer_system,
    sensor_noise_sources,
)
from .monitor import station_monitor


def add_brush(builder, config, period: float):
    """Export ``brush.speed_command``; return the per-side displacement port (zeros if inactive)."""
    if config.brush.active:
        brush = builder.AddNamedSystem("brush", brush_eccentricity(config.brush, period))
        builder.ExportInput(brush.get_input_port(), "brush.speed_command")
        return brush.get_output_port()
    sink = builder.AddNamedSystem("brush_speed", PassThrough(1))
    builder.ExportInput(sink.get_input_port(), "brush.speed_command")
    return builder.AddNamedSystem("no_brush", ConstantVectorSource(np.zeros(2))).get_output_port()


def add_sensor_noise(builder, config) -> dict:
    """The seeded noise of the sensors (``sensors.sensor_noise_sources``): {"load_cell": port (2),
    "ir": port (4)}."""
    sources = sensor_noise_sources(config.control_period, config.ir.period, config.noise_horizon, config.noise_seed)
    return {name: builder.AddNamedSystem(f"{name}_noise", source).get_output_port()
            for name, source in zip(("load_cell", "ir"), sources)}


def export_sensor_ports(builder, config, geom, *, position, velocity, true_force, ir_input, initial_ir,
                        noise, measured=None):
    """Load cells (unless ``measured`` is given), IR sensors and the monitor, and the contract's
    output ports.

    ``position``/``velocity``: nut position and velocity ports; ``true_force``: noiseless contact
    force; ``ir_input``: port with [x1, x2, wall_face_1, wall_face_2]; ``initial_ir``: the
    noiseless IR distances at the initial pose (what the sensors read before their first sample);
    ``noise``: the ports of ``add_sensor_noise``.
    """
    if measured is None:
        measured = add_load_cells(builder, true_force, config.load_cell, config.control_period, noise["load_cell"],
                                  initial_force=np.full(2, config.initial_force))
    elif config.load_cell.resolution > 0:
        quant = builder.AddNamedSystem("load_cell_quantizer", quantizer_system(2, config.load_cell.resolution))
        builder.Connect(measured, quant.get_input_port())
        measured = quant.get_output_port()
    ir = builder.AddNamedSystem("ir_sensors", ir_sensor_system(config.ir, initial_ir))
    ir_in = builder.AddNamedSystem("ir_sensors_input", Multiplexer([4, 4]))
    builder.Connect(ir_input, ir_in.get_input_port(0))
    builder.Connect(noise["ir"], ir_in.get_input_port(1))
    builder.Connect(ir_in.get_output_port(), ir.get_input_port())
    monitor = builder.AddNamedSystem("monitor", station_monitor(
        nut_travel(geom), config.load_cell.capacity, config.monitor_period))
    monitor_in = builder.AddNamedSystem("monitor_input", Multiplexer([2, 2]))
    builder.Connect(position, monitor_in.get_input_port(0))
    builder.Connect(measured, monitor_in.get_input_port(1))
    builder.Connect(monitor_in.get_output_port(), monitor.get_input_port())
    builder.ExportOutput(position, "ball_screw.position_measured")
    builder.ExportOutput(velocity, "ball_screw.velocity_measured")
    builder.ExportOutput(measured, "load_cell.force_measured")
    builder.ExportOutput(ir.get_output_port(), "ir.distance_measured")
    builder.ExportOutput(monitor.get_output_port(), "station.status")
    builder.ExportOutput(true_force, "sim.true_contact_force")


def initial_ir_reading(config, wall_faces) -> np.ndarray:
    """Noiseless IR distances at the station's initial pose with the wall at ``wall_faces``."""
    return ir_distances(config.ir.mounts, *config.initial_pose, wall_faces)
