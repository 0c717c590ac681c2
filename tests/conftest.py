import numpy as np
import pytest

from ropeclean_drake.physics.kinematics import Geometry


@pytest.fixture(scope="session")
def geom():
    return Geometry.default()


def workspace_grid(geom, n=21):
    for x1 in np.linspace(geom.x1_min, geom.x1_max, n):
        for x2 in np.linspace(-geom.x2_max, geom.x2_max, n):
            yield float(x1), float(x2)


SHORT_SCENARIO = """
name: short_sine
duration: 3.0
window: [1.0, 3.0]
wall:
  - {kind: sine, amplitude: 0.02, frequency: 0.4, start: 1.0}
thesis:
  ftic+dob: {max_min: 6.80, std: 3.66}
"""


@pytest.fixture
def short_scenario(tmp_path):
    """A 3 s scenario file (a 20 mm, 0.4 Hz sine from 1 s), for tests that run many closed loops."""
    path = tmp_path / "short_sine.yaml"
    path.write_text(SHORT_SCENARIO)
    return path


@pytest.fixture(scope="session")
def dask_cluster():
    """One LocalCluster of two workers for the tests that run on Dask (``montecarlo.tasks.dask_client``):
    started once per test process, not once per test. Results do not depend on the client (seeded
    draws, rows sorted), so sharing it changes no number."""
    from ropeclean_drake.montecarlo.tasks import dask_client
    with dask_client(workers=2) as client:
        yield client


def listening_sockets() -> set:
    """(address, port) of every TCP socket listening on this machine (``/proc/net/tcp``, ``tcp6``)."""
    import ipaddress
    out = set()
    for name, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        try:
            lines = open(name).read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            if state != "0A":   # LISTEN
                continue
            hex_ip, hex_port = local.split(":")
            raw = bytes.fromhex(hex_ip)
            # the kernel prints each 32-bit word in host (little-endian) order
            raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
            out.add((ipaddress.ip_address(raw), int(hex_port, 16)))
    return out


def off_loopback(sockets) -> list:
    """The sockets of ``sockets`` that listen beyond this machine (not on 127.0.0.0/8 or ::1)."""
    return sorted(str(a) + f":{p}" for a, p in sockets
                  if not (a.is_loopback or getattr(a, "ipv4_mapped", None) and a.ipv4_mapped.is_loopback))


def example(name: str):
    """The module of ``examples/NAME.py``, loaded in this process (its ``main(argv)`` runs without a
    new interpreter)."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "examples" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
