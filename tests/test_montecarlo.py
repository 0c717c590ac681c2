"""Monte-Carlo over the plant band, contact, brush, noise, stroke and wall."""

import math

import numpy as np
import pytest

from ropeclean_drake.config import ConfigError
from ropeclean_drake.model import loops
from ropeclean_drake.model.dob import DobConfig
from ropeclean_drake.model.gains import ImpedanceGains
from ropeclean_drake.montecarlo import draw, load_distributions, run_montecarlo, summarise, write_csv
from ropeclean_drake.montecarlo.tasks import run_arguments, wall_from_draw
from ropeclean_drake.scenarios import load_scenario

def test_a_draw_depends_only_on_seed_and_index_and_stays_in_its_ranges():
    d = load_distributions("climbing")
    forward = [draw(d, 7, i) for i in range(200)]
    assert draw(d, 7, 150) == forward[150]            # alone, out of order: the same draw
    assert draw(d, 8, 150) != forward[150]
    for p in forward:
        contact = d.contact[p["material"]][p["brush"]]
        assert contact.ke_scale[0] <= p["ke_scale"] <= contact.ke_scale[1]
        assert contact.be_scale[0] <= p["be_scale"] <= contact.be_scale[1]
        assert 0.98 <= p["a0_scale_left"] <= 1.02 and 0.98 <= p["a0_scale_right"] <= 1.02
        assert 0.26 <= p["stroke_x1"] <= 0.29 and 100 <= p["brush_rpm"] <= 300
        assert 10 <= p["wall_peak_to_peak_mm"] <= 100
        assert all(0 < p[f"wall_f{k}_hz"] <= 2.0 for k in range(1, 6))
    assert {p["material"] for p in forward} == {"glass", "stone"}
    assert {p["brush"] for p in forward} == {"general", "spiral", "v"}
    # a scenario that names its brush keeps it, and the rest of the draw is unchanged
    fixed = draw(d, 7, 3, brush="spiral")
    assert fixed["brush"] == "spiral" and fixed["a0_scale_left"] == forward[3]["a0_scale_left"]


def test_the_drawn_wall_has_the_drawn_peak_to_peak():
    params = draw(load_distributions("climbing"), 1, 4)
    comps = wall_from_draw(params, 21.0)
    t = np.arange(1.0, 21.0, 1e-3)
    total = sum(c.evaluate(t) for c in comps)
    assert np.ptp(total) * 1e3 == pytest.approx(params["wall_peak_to_peak_mm"], rel=1e-9)
    # it starts from where the wall was: no jump at its start (it jumped by 11 mm in this draw)
    around = np.arange(0.99, 1.01, 1e-3)
    wall = sum(c.evaluate(around) for c in comps)
    assert np.max(np.abs(np.diff(wall))) < 1e-3 * 2 * np.pi * 2.0 * params["wall_peak_to_peak_mm"] * 1e-3
    assert abs(wall[around < 1.0]).max() == 0.0


@pytest.mark.parametrize("bad, where", [
    ({"a0_scale": [0.9, 1.1]}, "a0_scale"),                        # wider than the band of (4.23)
    ({"wall": {"peak_to_peak_mm": [10, 150]}}, "peak_to_peak_mm"),   # beyond the 100 mm adjusting range
    ({"contact": {"glass": {"general": {"ke_scale": [2, 1]}}}}, "contact.glass.general.ke_scale"),
    ({"contact": {"glass": {"general": {"be_scale": [0.5, 3]}}}}, "be_scale"),   # b1 beyond +-100 %
    ({"contact": {}}, "contact"),
    ({"stroke_x1": [0.1, 0.3]}, "stroke_x1"),
    ({"sigma": 1}, "unknown key"),
    ("a0_scale: [1\n", "malformed YAML"),
    ("no_such_set", "unknown distributions"),
])
def test_bad_distributions_are_refused_with_the_key_named(bad, where):
    with pytest.raises(ConfigError, match=where):
        load_distributions(bad)


def test_the_dob_loop_polynomial_with_the_nominal_plant_factors_into_the_ftic_loop_q_and_pn():
    """With P = Pn the DOB leaves the loop's poles alone and adds Q's poles and Pn's zero:
    Dc[(Dq - Nq) Dn Nn + Nq Nn Dn] + Nc Nn Dq Nn = Dq Nn (Dc Dn + Nc Nn)."""
    gains = ImpedanceGains.load("thesis-sim")
    fc = 1.0
    roots = np.sort_complex(np.roots(loops.loop_polynomial(gains, None, DobConfig(cutoff_hz=fc))))
    Q, Pn = loops.q_filter(fc), loops.nominal_plant()
    expected = np.concatenate([np.roots(loops.loop_polynomial(gains)), np.roots(Q.den[0][0]),
                               np.roots(Pn.num[0][0])])
    assert np.allclose(roots, np.sort_complex(expected), rtol=1e-6, atol=1e-6)
    assert loops.loop_stable(gains, None, DobConfig(cutoff_hz=fc)) and loops.loop_stable(gains)


def test_the_band_plant_is_the_linear_station_plant():
    """plant_in_band and the linear station's side plants agree, scale for scale."""
    from ropeclean_drake.physics.drive import side_plants
    from ropeclean_drake.station import StationConfig
    params = draw(load_distributions(), 2, 0)
    _, station = run_arguments(load_scenario("sim_sine_0.4hz_30mm"), params, "linear")
    from ropeclean_drake.config import load_dataclass
    config = load_dataclass(StationConfig, {"kind": "linear", "linear": station["linear"], "contact": station["contact"]})
    for side, (a1, a0, ke, be) in zip(("left", "right"), side_plants(config)):
        P = loops.plant_in_band(params[f"a0_scale_{side}"], params["be_scale"], params["ke_scale"])
        num, den = P.num[0][0], P.den[0][0]
        assert np.allclose(den, [1.0, a1, a0]) and np.allclose(num, [be * a0, ke * a0])


@pytest.mark.slow
def test_a_small_montecarlo_on_a_local_cluster_gives_the_same_csv_with_one_and_two_workers(tmp_path, short_scenario):
    scenario = short_scenario
    from ropeclean_drake.montecarlo.tasks import dask_client
    files = {}
    for workers in (1, 2):
        with dask_client(workers) as client:
            rows = run_montecarlo(str(scenario), ["ftic+dob"], 3, seed=5, plant="linear", client=client,
                                  progress=False)
            if workers == 2:   # chosen draws, out of order: the same rows as the whole run's
                picked = run_montecarlo(str(scenario), ["ftic+dob"], 1, seed=5, plant="linear", client=client,
                                        progress=False, indices=[2, 0])
        assert [r["index"] for r in rows] == [0, 1, 2] and not any(r["error"] for r in rows)
        files[workers] = tmp_path / f"w{workers}.csv"
        write_csv(rows, files[workers])
    assert files[1].read_bytes() == files[2].read_bytes()
    strip = [{k: v for k, v in r.items() if k != "wall_time"} for r in picked + rows]
    assert strip[:2] == [strip[2], strip[4]]
    # the draws differ, so do the results; every loop of the default band is stable
    std = [r["std"] for r in rows]
    assert len(set(std)) == 3 and all(0 < s < 20 for s in std)
    assert all(r["stable"] is True for r in rows)
    s = summarise(rows)["ftic+dob"]
    assert s["n"] == 3 and s["p50"] <= s["p95"] <= s["worst"] == max(std) and s["failed"] == 0
    assert math.isfinite(s["p95"])


def test_the_cli_refuses_bad_samples_and_distributions(tmp_path, capsys):
    from ropeclean_drake.cli import main
    assert main(["montecarlo", "--scenario", "sim_sine_0.4hz_30mm", "--samples", "0", "--out", str(tmp_path)]) == 2
    assert "--samples must be >= 1" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("a0_scale: [0.5, 1.5]\n")
    assert main(["montecarlo", "--scenario", "sim_sine_0.4hz_30mm", "--distributions", str(bad),
                 "--out", str(tmp_path)]) == 2
    assert "a0_scale" in capsys.readouterr().err
    for indices in (["-1"], ["3", "3"]):
        with pytest.raises(ConfigError, match="indices"):
            run_montecarlo("sim_sine_0.4hz_30mm", ["ftic+dob"], 1, indices=[int(i) for i in indices], client=object())


def test_a_drawn_brush_phase_starts_the_station_at_rest():
    """With the brush at 300 rpm, 1.5 x its amplitude and a quarter-turn phase, the linear station's
    force stays near F0 at the start (it read 245 N at the first sample when the brush stepped the
    wall by A sin(phase) there), and the ripple is the brush's."""
    scenario = load_scenario("sim_sine_0.4hz_30mm_brush")
    params = dict(draw(load_distributions(), 11, 1, "general"), brush_rpm=300.0, brush_amplitude_scale=1.5,
                  brush_phase_left=math.pi / 2, brush_phase_right=-math.pi / 2)
    drawn, station = run_arguments(scenario, params, "linear")
    from ropeclean_drake.scenarios import run_scenario
    r = run_scenario(drawn, "ftic", "linear", controller_overrides={"gains": "thesis-tuned"},
                     station_overrides=station)
    start = r.t < 0.1
    ripple = params["ke_scale"] * 2290.0 * 1.5 * 3e-3 * 2   # ke x the brush's peak-to-peak
    assert np.max(np.abs(r.force[start] - 30.0)) < ripple


def test_a_bad_controller_or_mode_is_refused_before_any_run():
    with pytest.raises(ConfigError, match="gains"):
        run_montecarlo("sim_sine_0.4hz_30mm", ["ftic+dob"], 2, controller_overrides={"gains": {"M": -1.0}},
                       client=object())
    with pytest.raises(ConfigError, match="mode"):
        run_montecarlo("sim_sine_0.4hz_30mm", ["pid"], 2, client=object())


def test_the_servers_the_project_starts_listen_on_this_machine_only():
    """A Monte-Carlo's LocalCluster (scheduler, workers, no dashboard unless asked) and the Meshcat of
    ``simulate --meshcat/--html`` listen on loopback addresses only; both do listen (so the socket
    table is read right)."""
    from conftest import listening_sockets, off_loopback
    from ropeclean_drake.cli.simulation import local_meshcat
    from ropeclean_drake.montecarlo.tasks import dask_client
    before = listening_sockets()
    with dask_client(workers=1) as client:
        during = listening_sockets() - before
        port = int(client.scheduler_info()["address"].rsplit(":", 1)[1])
    assert off_loopback(during) == [] and port in {p for _, p in during}
    meshcat = local_meshcat()
    opened = listening_sockets() - before
    assert off_loopback(opened) == [] and meshcat.port() in {p for _, p in opened}
