"""Identification from logs: the q̈ estimate against the plant's true q̈, the log reader, the
identified description usable as a controller model."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.signal import butter, filtfilt

from ama_pin.core.errors import ConfigError
from ama_pin.model.description import load_arm_description
from ama_pin.model.identification import inertial_parameters
from ama_pin.model.robot import load_arm
from ama_pin.planning.excitation import ExcitationSettings
from ama_pin.experiment.setup import make_wind
from ama_pin.experiment.excite import (excitation_log_arrays, prepare_excitation, run_excitation,
                                 write_excitation_log)
from ama_pin.learned.identify import (IdentificationLog, IdentifySettings, identify, identify_logs,
                                   joint_derivatives, read_log, split_logs)
from ama_pin.experiment.scenario import load_scenario


@pytest.fixture(scope="module")
def excitation(tmp_path_factory):
    scenario = load_scenario("standard")
    run = run_excitation(scenario, 8.0, seed=7, settings=ExcitationSettings(
        period_s=4.0, harmonics=3, samples=60, max_iterations=2, sweep_s=4.0, sweep_ramp_s=0.25))
    out = tmp_path_factory.mktemp("excite")
    return run, write_excitation_log(run, out)


def test_acceleration_estimate_matches_the_plants_true_acceleration(excitation):
    """q̈ from the noisy encoder angles (zero-phase 4 Hz low-pass) against the plant's true q̈
    at the logged true states and torques, low-passed alike (the true q̈ jumps with each held
    torque): RMS error below 10 % of the RMS of q̈ for every joint."""
    run, _ = excitation
    log, plant = run.result.log, run.plant
    t = log.t_s
    true = np.array([plant.acceleration(t[k], log.q_true_rad[k], log.dq_true_rad_s[k],
                                        0.5 * (log.tau_sent_nm[k] + log.tau_sent_nm[max(k - 1, 0)]))
                     for k in range(len(t))])
    _, _, ddq = joint_derivatives(t, log.q_meas_rad, 4.0)
    b, a = butter(4, 4.0 / 50.0)
    true_smooth = filtfilt(b, a, true, axis=0)
    inner = slice(50, -50)
    for j in range(3):
        scale = np.sqrt(np.mean(true[inner, j] ** 2))
        assert np.sqrt(np.mean((ddq[inner, j] - true_smooth[inner, j]) ** 2)) < 0.1 * scale


@pytest.mark.parametrize("fit", ["consistent", "scale+payload"])
def test_identify_writes_a_consistent_description_that_validates(excitation, tmp_path, fit):
    """ama identify's library call, either fit: a loadable description (every inertia checked
    by the reader) whose 3-DOF model has the identified π, the held-out torque error far below
    the nominal model's; scale + payload: the payload of the standard plant within 15 % on this
    short log; consistent: the plant's gravity within 3 % on the logged configurations."""
    run, path = excitation
    out = tmp_path / "arm.toml"
    report = identify_logs([path], out, settings=IdentifySettings(fit=fit))
    desc = load_arm_description(out)
    assert desc.friction is not None
    val = report["validation_torque_rms_nm"]
    assert np.sqrt(np.mean(np.square(val["identified"]))) < 0.2 * np.sqrt(np.mean(np.square(val["nominal"])))
    assert all(p["std"] >= 0 for p in report["inertial_parameters"])
    identified = load_arm(out).model
    np.testing.assert_allclose(inertial_parameters(identified),
                               [p["value"] for p in report["inertial_parameters"]], atol=1e-9)
    if fit == "scale+payload":
        assert any(b.name == "identified_payload" for b in desc.bodies)
        assert report["structured"]["payload_kg"]["value"] == pytest.approx(0.3, rel=0.15)
        # π = s·π_description + m_p·π_payload, and the payload sits on the last body only: every
        # parameter of the other bodies is s·π_description, so its standard deviation is
        # |π_i|·σ_s, the same relative spread σ_s / s as the mass scale's
        scale = report["structured"]["mass_scale"]
        assert 0 < scale["std"] < 0.1 * scale["value"]
        others = [p for p in report["inertial_parameters"][:20] if abs(p["value"]) > 1e-9]
        assert len(others) >= 8
        for p in others:
            assert p["std"] / abs(p["value"]) == pytest.approx(scale["std"] / scale["value"],
                                                               rel=1e-9)
        return
    plant = load_arm().with_payload(0.3, 1.15)
    for q in run.result.log.q_true_rad[::50]:
        g_true = pin.computeGeneralizedGravity(plant, plant.createData(), q)
        g_fit = pin.computeGeneralizedGravity(identified, identified.createData(), q)
        assert np.linalg.norm(g_fit - g_true) < 0.03 * np.linalg.norm(g_true)


def test_read_log_refuses_bad_input(tmp_path):
    """A missing file, a wrong suffix and a log without the needed arrays → ConfigError."""
    with pytest.raises(ConfigError, match="no such file"):
        read_log(tmp_path / "none.npz")
    (tmp_path / "x.csv").write_text("1")
    with pytest.raises(ConfigError, match="npz"):
        read_log(tmp_path / "x.csv")
    np.savez(tmp_path / "bad.npz", t_s=np.arange(100.0))
    with pytest.raises(ConfigError, match="missing"):
        read_log(tmp_path / "bad.npz")


def test_excitation_log_carries_the_base_motion(excitation):
    """The simulated log holds the base's pose, velocity and acceleration per control step."""
    run, _ = excitation
    arrays = excitation_log_arrays(run)
    n = len(arrays["t_s"])
    assert arrays["base_velocity"].shape == (n, 6) and arrays["base_acceleration"].shape == (n, 6)
    assert np.abs(arrays["base_acceleration"]).max() > 0


def _identified_scenario(tmp_path, controller: dict):
    """The standard scenario, 0.5 s, with ``controller`` (keys of [controller]: ``model`` set,
    any other added)."""
    from tests.toml_edit import edited_toml

    model = {f"controller.{k}": v for k, v in controller.items() if k == "model"}
    others = {f"controller.{k}": v for k, v in controller.items() if k != "model"}
    return edited_toml("standard", {"reference.duration_s": 0.5, **model},
                       tmp_path / "identified.toml", added=others)


def test_identified_model_in_a_scenario(excitation, tmp_path):
    """`model = "identified"` with the description beside the scenario file runs the plain MPC
    on FullDynamics of that description; the CLI writes the same file."""
    from ama_pin.cli import main
    from ama_pin.experiment.assemble import run_scenario
    from ama_pin.experiment.setup import controller_dynamics

    _, path = excitation
    assert main(["identify", str(path), "--out", str(tmp_path / "arm.toml")]) == 0
    scenario = load_scenario(_identified_scenario(
        tmp_path, {"model": "identified", "identified_description": "arm.toml"}))
    dyn = controller_dynamics(scenario, load_arm())
    assert dyn.name == "identified"
    plant_like = load_arm(tmp_path / "arm.toml").model
    assert dyn.model.inertias[3].mass == pytest.approx(plant_like.inertias[3].mass)
    assert dyn.model.inertias[3].mass > load_arm().model.inertias[3].mass + 0.2  # the payload
    result = run_scenario(scenario, "mpc", 0)
    assert result.metrics["constraint_violations"] == 0


@pytest.mark.parametrize("controller, field", [
    ({"model": "identified"}, "identified_description"),
    ({"model": "full", "identified_description": "arm.toml"}, "identified_description"),
    ({"model": "identified", "identified_description": "none.toml"}, "identified_description"),
    ({"identified_descripton": "arm.toml"}, "identified_descripton"),
])
def test_identified_model_settings_are_checked(tmp_path, controller, field):
    """Missing, misplaced, missing-file and misspelt keys → ConfigError naming the field."""
    (tmp_path / "arm.toml").write_text("")
    with pytest.raises(ConfigError) as info:
        load_scenario(_identified_scenario(tmp_path, controller))
    assert field in info.value.field


@pytest.mark.parametrize("argv, needle", [
    (["excite", "--duration", "15"], "whole number"),
    (["excite", "--backend", "sim", "--emulate"], "--backend can"),
    (["identify", "none.npz", "--out", "x.toml"], "no such file"),
    (["identify", "--out", "x.toml"], "--excite"),
    (["identify", "--excite", "a.npz", "--out", "x.toml"], "--excite"),
    (["identify", "--excite", "--out", "x.toml", "--fit", "scale+payload", "--prior-std", "0"],
     "--prior-std"),
])
def test_cli_bad_input_exits_2_naming_the_argument(argv, needle, capsys, tmp_path, monkeypatch):
    """ama excite / identify refuse bad input with exit 2 before any run, nothing written."""
    from ama_pin.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert needle in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_identify_excite_fits_the_excitation_it_ran_and_keeps_the_users_file(
        excitation, tmp_path, monkeypatch, capsys):
    """`ama identify --excite` hands its excitation arguments to the excitation of `ama excite`
    (replaced here by one that returns the module's log) and fits that log; a second call
    refuses the existing --out before any excitation (exit 2, the file unchanged), and --force
    replaces it."""
    import ama_pin.cli.identify as command
    from ama_pin.cli import main

    _, path = excitation
    seen = []

    def fake_excite(args):
        seen.append((args.duration, args.period, args.scenario, args.excite_out))
        return None, path, None

    monkeypatch.setattr(command, "excite", fake_excite)
    out = tmp_path / "arm.toml"
    argv = ["identify", "--excite", "--duration", "8", "--period", "4", "--excite-out",
            str(tmp_path / "log"), "--out", str(out)]
    assert main(argv) == 0
    assert seen == [(8.0, 4.0, "standard", str(tmp_path / "log"))]
    written = out.read_text()
    assert "identified_link3" in written and "not seen by this excitation" in capsys.readouterr().out
    out.write_text(written + "# the user's note\n")
    assert main(argv) == 2 and "exists" in capsys.readouterr().err
    assert len(seen) == 1 and out.read_text().endswith("# the user's note\n")
    assert main(argv + ["--force"]) == 0 and out.read_text() == written


def _synthetic_log(excitation, plant, wind, rng, q_sigma_rad, dt_s=0.01, fine=5):
    """A log along ``excitation`` (open loop): the torque that makes ``plant`` (a Pinocchio
    model) follow it exactly (rnea) plus the standard friction, minus the wind, held over each
    control period (its mean over the period); encoder noise on the angles."""
    tf = np.arange(int(round(excitation.duration_s / dt_s)) * fine + 1) * dt_s / fine
    q, dq, ddq = excitation.evaluate(tf)
    data = plant.createData()
    tau = np.array([pin.rnea(plant, data, q[k], dq[k], ddq[k]) for k in range(len(tf))])
    tau += 0.05 * dq + 0.1 * np.tanh(dq / 0.01) - wind.many(tf)
    n = len(tf) // fine
    held = np.vstack([tau[:n * fine].reshape(n, fine, 3).mean(axis=1), tau[-1:]])
    return IdentificationLog(tf[::fine], q[::fine] + q_sigma_rad * rng.standard_normal((n + 1, 3)),
                             held, None, None, None, "synthetic")


def test_friction_identified_under_the_standard_wind():
    """On a short synthetic excitation of the standard plant (0.3 kg, links ×1.15, viscous 0.05
    N·m·s/rad, Coulomb 0.1 N·m) with the standard wind (0.1 N·m at 0.5 Hz + 0.05 N·m at 1.3 Hz,
    random phases per joint) and encoder noise: the wind's two tones are found (to 0.01 Hz) and
    fitted, and every friction coefficient comes within 10 %, the payload within 2 % (the
    consistent fit: viscous within 15 %, Coulomb within 10 %). Fitted as
    white noise (no tones), the wind puts a viscous coefficient more than 20 % off."""
    arm = load_arm()
    scenario = load_scenario("standard")
    excitation, _ = prepare_excitation(scenario, 14.0, ExcitationSettings(
        period_s=4.0, harmonics=3, samples=60, max_iterations=2), arm=arm)  # 4 s + 10 s sweep
    log = _synthetic_log(excitation, arm.with_payload(0.3, 1.15), make_wind(scenario, 31),
                         np.random.default_rng(4), 2e-4)
    train, _, _ = split_logs([log, log], IdentifySettings())  # train on one, the other held out
    ident = identify(train, arm, IdentifySettings())
    assert sorted(ident.disturbance_tones_hz) == pytest.approx([0.5, 1.3], abs=0.01)
    st = ident.structured
    assert np.all(np.abs(st.viscous_nm_s_rad / 0.05 - 1) < 0.1), st.viscous_nm_s_rad
    assert np.all(np.abs(st.coulomb_nm / 0.1 - 1) < 0.1), st.coulomb_nm
    assert st.payload_kg == pytest.approx(0.3, rel=0.02)
    # the default, consistent fit: 30 inertial parameters beside the friction on a 4 s period
    # (measured: viscous 2–12 % off, joint 2's trading with its inertia; Coulomb within 10 %)
    viscous, coulomb = ident.friction()
    assert np.all(np.abs(viscous / 0.05 - 1) < 0.15), viscous
    assert np.all(np.abs(coulomb / 0.1 - 1) < 0.1), coulomb
    white = identify(train, arm, IdentifySettings(disturbance_tones=0)).structured
    assert np.max(np.abs(white.viscous_nm_s_rad / 0.05 - 1)) > 0.2
