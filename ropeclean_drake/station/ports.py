"""The station port contract (docs/design.md): name -> (direction, size, unit)."""

CONTRACT_PORTS = {
    "ball_screw.position_command": ("in", 2, "m"),
    "brush.speed_command": ("in", 1, "rad/s"),
    "ball_screw.position_measured": ("out", 2, "m"),
    "ball_screw.velocity_measured": ("out", 2, "m/s"),
    "load_cell.force_measured": ("out", 2, "N"),
    "ir.distance_measured": ("out", 4, "m"),
    "station.status": ("out", 1, "-"),
    "sim.wall_offset": ("in", 2, "m, rad"),
    "sim.true_contact_force": ("out", 2, "N"),
}


def port_signature(system) -> dict:
    """{port name: (direction, size)} of a system's exported ports."""
    out = {}
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i)
        out[port.get_name()] = ("in", port.size())
    for i in range(system.num_output_ports()):
        port = system.get_output_port(i)
        out[port.get_name()] = ("out", port.size())
    return out
