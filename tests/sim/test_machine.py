"""The simulated machine is not its parameter file (physics.md "The machine as it is").

Machines drawn from their tolerances, transducer errors in the logged signals, the
machine temperature, the skid-friction field, and the truth that records them.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from formats import LogReader
from model.params import ShearerParams
from sim import Command, build_scenario, draw_machine, ideal_machine, write_log
from sim.machine import CLIP_SIGMA, friction_drift, friction_field
from tests.sim.analysis import COL
from tests.sim.conftest import SEED, record, with_changes

#: Machines drawn for the statistical tests. The sample sd of N normal draws has a
#: relative sd of 1/sqrt(2N) = 1.6 %; clipping at 3 sigma lowers the sd by 0.4 %.
N_DRAWS = 2000
#: Accepted relative difference of a sample sd from the stated tolerance (5 sigma).
SD_TOLERANCE = 0.08


def _machine_truth(path: Path) -> dict[str, object]:
    with LogReader(path) as r:
        truth = r.metadata["shearer.truth"]
        assert set(truth) >= {"events", "strain_gains", "machine", "machine_number", "ideal"}
        doc: dict[str, object] = json.loads(truth["machine"])
        assert truth["ideal"] == ("true" if doc["ideal"] else "false")
        assert truth["machine_number"] == ("" if doc["number"] is None else str(doc["number"]))
        # the machine's truth is in shearer.truth only: the parameter record is the file's
        assert "machine" not in r.metadata["shearer.scenario"]
    return doc


def test_a_machine_number_fixes_the_machine_across_seeds(
        tmp_path: Path, sim_params: ShearerParams) -> None:
    sc = build_scenario("plain-coal", sim_params, SEED, 0.2)
    docs = []
    for k, (seed, number) in enumerate(((SEED, 7), (SEED + 1, 7), (SEED, 8))):
        path = tmp_path / f"{k}.mcap"
        write_log(with_changes(sc, seed=seed), sim_params, path,
                  machine=draw_machine(sim_params, number))
        docs.append(_machine_truth(path))
    assert docs[0] == docs[1]
    assert docs[0]["number"] == 7 and docs[0]["ideal"] is False
    for key in ("parameters", "sensor_errors", "strain_gains"):
        assert docs[0][key] != docs[2][key], key
    # the truth holds the machine the run integrated
    true = draw_machine(sim_params, 7).params
    assert docs[0]["parameters"]["M_c"] == true.chassis.M_c   # type: ignore[index]
    assert true.chassis.M_c != sim_params.chassis.M_c


def test_drawn_parameters_spread_as_their_tolerances(sim_params: ShearerParams) -> None:
    tol = sim_params.parameter_tolerances()
    names = [n for n in tol if n != "mu"]
    draws = np.empty((N_DRAWS, len(names)))
    for i in range(N_DRAWS):
        p = draw_machine(sim_params, 10_000 + i).params
        for j, name in enumerate(names):
            section = p.chassis if hasattr(p.chassis, name) else p.arm
            draws[i, j] = getattr(section, name)
    err = draws - np.array([tol[n].nominal for n in names])
    sd = np.array([tol[n].sd for n in names])
    np.testing.assert_allclose(err.std(axis=0) / sd, 1.0, atol=SD_TOLERANCE)
    assert np.all(np.abs(err.mean(axis=0)) < 5.0 * sd / math.sqrt(N_DRAWS))
    assert np.all(np.abs(err) <= CLIP_SIGMA * sd * (1 + 1e-12))
    corr = np.corrcoef(err, rowvar=False)     # independent draws
    assert np.abs(corr - np.eye(len(names))).max() < 5.0 / math.sqrt(N_DRAWS)


def test_drawn_sensor_errors_spread_as_their_tolerances(sim_params: ShearerParams) -> None:
    tr = sim_params.transducer_tolerances()
    st = sim_params.sensor_tolerance
    stated = {   # field of SensorErrors -> its 1-sigma
        "drive_torque_gain": tr["drive_torque"].gain_sd,
        "drive_torque_zero": tr["drive_torque"].zero_sd,
        "haulage_force_gain": tr["haulage_force"].gain_sd,
        "haulage_force_zero": tr["haulage_force"].zero_sd,
        "cylinder_moment_gain": tr["cylinder_moment"].gain_sd,
        "cylinder_moment_zero": tr["cylinder_moment"].zero_sd,
        "arm_angle_zero": tr["arm_angle"].zero_sd,
        "inclinometer_zero": tr["inclinometer"].zero_sd,
        "accel_bias": tr["accelerometer"].zero_sd,
        "accel_scale": tr["accelerometer"].gain_sd,
        "accel_tempco": tr["accelerometer"].drift_sd,
        "gyro_bias": tr["gyro"].zero_sd,
        "strain_zero": tr["strain"].zero_sd,
        "strain_tempco": tr["strain"].drift_sd,
    }
    errors = [draw_machine(sim_params, 10_000 + i).errors for i in range(N_DRAWS)]
    for name, sd in stated.items():
        x = np.array([np.ravel(getattr(e, name)) for e in errors])
        assert x.std() / sd == pytest.approx(1.0, abs=SD_TOLERANCE), name
        assert abs(x.mean()) < 5.0 * sd / math.sqrt(x.size), name
    tempco = np.abs(np.array([e.strain_tempco for e in errors]))
    assert st.strain_tempco_min <= tempco.min() and tempco.max() <= st.strain_tempco_max
    seal = np.array([e.cylinder_seal for e in errors])
    assert np.all(seal == st.cylinder_seal * st.cylinder_moment_fs)
    gains = np.array([draw_machine(sim_params, 10_000 + i).strain_gains
                      for i in range(N_DRAWS)]) / sim_params.strain.as_array() - 1.0
    assert gains.std() == pytest.approx(sim_params.faults.strain_gain_sd, rel=SD_TOLERANCE)


def test_the_ideal_machine_is_the_file(tmp_path: Path, sim_params: ShearerParams) -> None:
    m = ideal_machine(sim_params)
    assert m.params == sim_params and m.ideal and not m.friction_varies
    assert m.errors.is_zero() and not draw_machine(sim_params, 1).errors.is_zero()
    path = tmp_path / "ideal.mcap"
    write_log(build_scenario("plain-coal", sim_params, SEED, 0.2), sim_params, path, machine=m)
    doc = _machine_truth(path)
    assert doc["number"] is None and doc["ideal"] is True
    for name, value in doc["parameters"].items():   # type: ignore[attr-defined]
        section = sim_params.chassis if hasattr(sim_params.chassis, name) else sim_params.arm
        assert value == getattr(section, name), name

    def values(x: object) -> list[float]:
        if isinstance(x, dict):
            return [v for item in x.values() for v in values(item)]
        return [float(x)]  # type: ignore[arg-type]

    assert set(values(doc["sensor_errors"])) == {0.0}
    assert doc["friction"] == {"varies": False, "median": sim_params.environment.mu}


def _logged_and_true(tmp_path: Path, params: ShearerParams, number: int, duration_s: float
                     ) -> tuple[dict[str, dict[str, np.ndarray]], np.ndarray]:
    """The log of machine ``number`` and its 1 kHz record at the logged samples' steps."""
    machine = draw_machine(params, number)
    sc = build_scenario("plain-coal", params, SEED, duration_s)
    path = tmp_path / "log.mcap"
    write_log(sc, params, path, machine=machine)
    rec = record(sc, params, machine=machine)
    epoch = round(params.simulation.start_epoch_s) * 10**9
    step_ns = round(params.simulation.step * 1e9)
    logged: dict[str, dict[str, np.ndarray]] = {}
    with LogReader(path) as r:
        for topic in ("/cutter", "/haulage", "/hydraulics", "/inclinometer", "/strain",
                      "/imu/chassis_left", "/imu/arm_right"):
            cols = r.read_columns(topic)
            steps = (cols.log_time_ns - epoch) // step_ns
            logged[topic] = {k: np.asarray(v) for k, v in cols.items()} | {"step": steps}
    return logged, rec


def _fit(true: np.ndarray, logged: np.ndarray) -> tuple[float, float]:
    """Least-squares gain error and zero of ``logged = (1 + gain) true + zero``."""
    A = np.column_stack([true, np.ones_like(true)])
    (slope, zero), *_ = np.linalg.lstsq(A, logged, rcond=None)
    return float(slope - 1.0), float(zero)


def test_logged_transducers_carry_the_drawn_errors(tmp_path: Path,
                                                   sim_params: ShearerParams) -> None:
    """20 s of plain coal (drums spinning up, haulage starting, cutting): each logged
    channel against the truth gives back the machine's drawn gain and zero, within what
    the white noise leaves (sd of the fitted zero ~ noise / sqrt(n), a few per cent of
    the drawn zero's sd)."""
    number = 3
    e = draw_machine(sim_params, number).errors
    log, rec = _logged_and_true(tmp_path, sim_params, number, 20.0)

    def true(topic: str, column: str) -> np.ndarray:
        return rec[log[topic]["step"], COL[column]]

    for k, (side, d) in enumerate((("left", "l"), ("right", "r"))):
        gain, zero = _fit(true("/cutter", f"T_d{d}"), log["/cutter"][f"torque_{side}_nm"])
        assert gain == pytest.approx(e.drive_torque_gain[k], abs=0.004)
        assert zero == pytest.approx(e.drive_torque_zero[k], abs=100.0)
        gain, zero = _fit(true("/haulage", f"F_h{d}"), log["/haulage"][f"force_{side}_n"])
        assert gain == pytest.approx(e.haulage_force_gain[k], abs=0.004)
        assert zero == pytest.approx(e.haulage_force_zero[k], abs=300.0)
        offset = log["/hydraulics"][f"arm_angle_{side}_rad"] - true("/hydraulics", f"beta_{d}")
        assert offset.mean() == pytest.approx(e.arm_angle_zero[k], abs=2e-5)
        # the cylinder moment: the arm's moment plus the seal friction along the ram
        # motion, through the transducer. It barely changes over the log, so rather than
        # fit its gain: the drawn errors leave only white noise of the datasheet sd (a
        # gain 1 % off would move the mean by ~760 N m against 4 sd / sqrt(n) ~ 540 N m)
        seal = np.tanh(true("/hydraulics", f"lock_rate_{d}")
                       / sim_params.sensor_tolerance.seal_speed)
        M = true("/hydraulics", f"M_r{d}")
        model = ((1.0 + e.cylinder_moment_gain[k]) * (M + e.cylinder_seal[k] * seal)
                 + e.cylinder_moment_zero[k])
        resid = log["/hydraulics"][f"moment_{side}_nm"] - model
        sd = sim_params.sensors.cylinder_moment_sd
        assert abs(resid.mean()) < 4.0 * sd / math.sqrt(resid.size)
        assert resid.std() == pytest.approx(sd, rel=0.05)
    pitch = log["/inclinometer"]["pitch_rad"] - true("/inclinometer", "theta_z")
    assert pitch.mean() == pytest.approx(e.inclinometer_zero, abs=2e-5)
    gyro = log["/imu/chassis_left"]["angular_velocity.z"] - true("/imu/chassis_left",
                                                                 "theta_z_dot")
    # 4 sd of the mean of the white noise (2.5e-3 rad/s a sample), 5 % of the bias's sd
    assert gyro.mean() == pytest.approx(e.gyro_bias[0],
                                        abs=4.0 * sim_params.sensors.gyro_sd / math.sqrt(gyro.size))
    # accelerometers: the specific force barely changes (gravity dominates), so the drawn
    # scale, bias and tempco must leave only the white noise (a scale 0.1 % off would
    # move the mean by ~0.01 m/s^2 against 4 sd / sqrt(n) ~ 9e-4 m/s^2)
    sd = sim_params.sensors.accel_sd
    for i, (topic, cols) in ((0, ("/imu/chassis_left", ("a_dcl", "a_hcl"))),
                             (3, ("/imu/arm_right", ("a_theta_r", "a_r_r")))):
        dT = true(topic, "temperature") - sim_params.temperature.ambient
        for axis, col in enumerate(cols):
            model = ((1.0 + e.accel_scale[i][axis]) * true(topic, col)
                     + e.accel_bias[i][axis] + e.accel_tempco[i][axis] * dT)
            resid = log[topic][f"linear_acceleration.{'xy'[axis]}"] - model
            assert abs(resid.mean()) < 4.0 * sd / math.sqrt(resid.size), (topic, col)
            assert resid.std() == pytest.approx(sd, rel=0.05), (topic, col)
    gains = draw_machine(sim_params, number).strain_gains
    assert gains is not None
    strain = log["/strain"]["chassis_microstrain"] - true("/strain", "eps_force_c") / gains[0] * 1e6
    assert strain.mean() == pytest.approx(e.strain_zero[0], abs=1.5)


def test_temperature_rises_while_cutting_falls_in_stops_and_drifts_the_strain_zeros(
        tmp_path: Path, sim_params: ShearerParams) -> None:
    """The first-order thermal model (physics.md: 15 -> 35 deg C while cutting, falling in
    stops) with a 4 s time constant, drives on from 1 s to 9 s: the record follows
    the exact solution, and each strain gauge's logged zero follows its tempco."""
    tau = 4.0
    params = sim_params.replace("temperature", time_constant=tau)
    temp = params.temperature
    sc = dataclasses.replace(
        build_scenario("plain-coal", params, SEED, 16.0),
        commands=(Command(0.0, 0.0, False, False), Command(1.0, 0.0, True, True),
                  Command(9.0, 0.0, False, False)))
    machine = draw_machine(params, 5)
    rec = record(sc, params, machine=machine)
    t = np.arange(rec.shape[0]) * params.simulation.step
    T_on = temp.cutting + (temp.ambient - temp.cutting) * np.exp(-(t - 1.0) / tau)
    T_9 = temp.cutting + (temp.ambient - temp.cutting) * math.exp(-8.0 / tau)
    exact = np.where(t <= 1.0, temp.ambient,
                     np.where(t <= 9.0, T_on,
                              temp.ambient + (T_9 - temp.ambient) * np.exp(-(t - 9.0) / tau)))
    np.testing.assert_allclose(rec[:, COL["temperature"]], exact, atol=0.02)
    assert rec[:, COL["temperature"]].max() > temp.ambient + 0.8 * (temp.cutting - temp.ambient)
    # the logged strain zeros: zero + tempco (T - T_ambient)
    path = tmp_path / "hot.mcap"
    write_log(sc, params, path, machine=machine)
    gains = machine.strain_gains
    assert gains is not None
    with LogReader(path) as r:
        cols = r.read_columns("/strain")
    steps = (cols.log_time_ns - round(params.simulation.start_epoch_s) * 10**9) // 10**6
    e = machine.errors
    for k, (name, col) in enumerate((("chassis_microstrain", "eps_force_c"),
                                     ("arm_left_microstrain", "eps_force_l"),
                                     ("arm_right_microstrain", "eps_force_r"))):
        offset = np.asarray(cols[name]) - rec[steps, COL[col]] / gains[k] * 1e6
        dT = rec[steps, COL["temperature"]] - temp.ambient
        (tempco, zero), *_ = np.linalg.lstsq(np.column_stack([dT, np.ones_like(dT)]), offset,
                                             rcond=None)
        assert zero == pytest.approx(e.strain_zero[k], abs=0.2)
        assert tempco == pytest.approx(e.strain_tempco[k], abs=0.02)


def test_friction_field_range_and_correlation_length(sim_params: ShearerParams) -> None:
    """Over 100 faces of 300 m: the friction stays in 0.15-0.30 with its median at the
    file's 0.20, and its along-face autocorrelation falls to about 1/e at 20 m (the
    correlation estimate's sd is about sqrt(20 m / 30 km) = 0.03)."""
    tol = sim_params.tolerance
    step = sim_params.geology.grid_step
    n = round(300.0 / step)
    rng = np.random.default_rng(20260105)
    m = tol.mu_latent_mean(sim_params.environment.mu)
    erf = np.vectorize(math.erf)
    fields, values = [], []
    for _ in range(100):
        field = friction_field(n, sim_params, rng)
        z = field + friction_drift(None, 0.0, sim_params, rng)
        span = tol.mu_max - tol.mu_min
        values.append(tol.mu_min + span * 0.5 * (1.0 + erf(z / math.sqrt(2.0))))
        # the along-face part alone (the drift is one offset over a face)
        fields.append(tol.mu_min + (tol.mu_max - tol.mu_min) * 0.5 * (1.0 + erf(
            (m + (field - m) / math.sqrt(1.0 - tol.mu_drift_share)) / math.sqrt(2.0))))
    mu_all = np.concatenate(values)
    assert tol.mu_min < mu_all.min() and mu_all.max() < tol.mu_max
    assert np.median(mu_all) == pytest.approx(sim_params.environment.mu, abs=0.01)
    assert mu_all.std() == pytest.approx(tol.mu_sd(sim_params.environment.mu), rel=0.1)
    f = np.array(fields)
    d = f - f.mean()
    var = float(np.mean(d * d))
    for L in (5.0, 20.0, 60.0):
        lag = round(L / step)
        acf = float(np.mean(d[:, :-lag] * d[:, lag:])) / var
        # exponential correlation of the latent field, a little lower after the
        # transform into the range
        assert acf == pytest.approx(math.exp(-L / tol.mu_length), abs=0.1), L


def test_friction_drifts_over_a_shift(sim_params: ShearerParams) -> None:
    """The drift term: stationary, variance drift_share, correlation time mu_drift_time."""
    tol = sim_params.tolerance
    rng = np.random.default_rng(7)
    dt = 600.0
    n_paths, n_steps = 400, 12        # 2 h in 10 min steps
    d = np.empty((n_paths, n_steps + 1))
    for i in range(n_paths):
        d[i, 0] = friction_drift(None, 0.0, sim_params, rng)
        for k in range(n_steps):
            d[i, k + 1] = friction_drift(float(d[i, k]), dt, sim_params, rng)
    assert d.var(axis=0).mean() == pytest.approx(tol.mu_drift_share, rel=0.15)
    r = np.corrcoef(d[:, 0], d[:, -1])[0, 1]
    assert r == pytest.approx(math.exp(-n_steps * dt / tol.mu_drift_time), abs=0.12)

