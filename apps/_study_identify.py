"""Study Q5 and the identified model of Q1–Q3: identify the standard plant from an excitation.

:func:`identified_arm` runs one excitation on the standard scenario (training seed, not 0–2),
identifies it with ``ama identify``'s library functions and writes the identified description
and a scenario whose controllers use it (``[controller] model = "identified"``) into the study's
folder. :func:`identification_job` is one cell of Q5: an excitation with the encoder noise, the
wind and the duration of the spec, the MIT sensor's quantisation applied to the log (16-bit
angles over ±12.5 rad, 12-bit torques over ±10 N·m) when asked, and the identification errors
against the plant's true payload, friction and mass scale.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from apps import _study_closed_loop as cl

IDENTIFY_SEED = 900
"""Disturbance seed of the study's identification excitations (never a measured seed 0–2)."""
Q_RANGE_RAD, Q_BITS = 12.5, 16
TAU_RANGE_NM, TAU_BITS = 10.0, 12


@dataclass(frozen=True)
class IdentSpec:
    """One identification cell.

    Attributes:
        duration_s: excitation length [s] (whole periods plus the friction sweep).
        noise_scale: factor on the encoder noise of the standard scenario.
        wind_scale: factor on its wind.
        quantise: apply the MIT sensor's quantisation to the logged q and τ.
        seed: disturbance seed.
        max_iterations: of the excitation's optimiser.
        period_s: period of the excitation [s].
        harmonics: of the excitation.
        sweep_s: the friction sweep at the end of the excitation [s] (0: none).
    """

    duration_s: float = 20.0
    noise_scale: float = 1.0
    wind_scale: float = 1.0
    quantise: bool = False
    seed: int = IDENTIFY_SEED
    max_iterations: int = 40
    period_s: float = 10.0
    harmonics: int = 5
    sweep_s: float = 10.0


def quantised(x: np.ndarray, full_range: float, bits: int) -> np.ndarray:
    """``x`` on the grid of an unsigned ``bits``-bit code over [−range, range] (truncating, as
    the MIT codec packs)."""
    step = 2.0 * full_range / (2**bits - 1)
    return np.floor((np.clip(x, -full_range, full_range) + full_range) / step) * step - full_range


def excitation_log(spec: IdentSpec):
    """(IdentificationLog, scenario) of one excitation run of the spec."""
    from ama_pin.planning.excitation import ExcitationSettings
    from ama_pin.experiment.excite import excitation_log_arrays, run_excitation
    from ama_pin.learned.identify import IdentificationLog

    scenario = cl.build_scenario(cl.RunSpec(wind_scale=spec.wind_scale))
    noise = scenario.noise
    scenario = dataclasses.replace(scenario, noise=dataclasses.replace(
        noise, q_sigma_rad=noise.q_sigma_rad * spec.noise_scale,
        dq_sigma_rad_s=noise.dq_sigma_rad_s * spec.noise_scale))
    run = run_excitation(scenario, spec.duration_s, spec.seed,
                         settings=ExcitationSettings(max_iterations=spec.max_iterations,
                                                     period_s=spec.period_s,
                                                     harmonics=spec.harmonics,
                                                     sweep_s=spec.sweep_s,
                                                     samples=200 if spec.harmonics > 3 else 60))
    a = excitation_log_arrays(run)
    q, tau = a["q_meas_rad"], a["tau_sent_nm"]
    if spec.quantise:
        q, tau = quantised(q, Q_RANGE_RAD, Q_BITS), quantised(tau, TAU_RANGE_NM, TAU_BITS)
    log = IdentificationLog(a["t_s"], q, tau, a["base_pose_xyz_quat"], a["base_velocity"],
                            a["base_acceleration"], f"excitation seed {spec.seed}")
    return log, scenario


def identify_log(log, arm=None):
    """(Identification, validation RMS) on one log, its last quarter held out."""
    from ama_pin.model.robot import load_arm
    from ama_pin.learned.identify import IdentifySettings, identify, split_logs, validation_rms

    arm = arm or load_arm()
    settings = IdentifySettings(fit="scale+payload")  # the study reads its payload and scale
    train, held_out, _ = split_logs([log], settings)
    ident = identify(train, arm, settings)
    return ident, validation_rms(ident, held_out)


def errors(ident, validation: dict, scenario) -> dict:
    """Relative identification errors against the plant's truth, and the validation ratios."""
    plant = scenario.plant
    st = ident.structured
    rel = lambda est, true: float(abs(est - true) / true)  # noqa: E731
    val = {k: np.sqrt(np.mean(np.square(v))) for k, v in validation.items()}
    return {
        "payload_kg": st.payload_kg, "payload_error": rel(st.payload_kg, plant.payload_kg),
        "mass_scale": st.mass_scale,
        "mass_scale_error": rel(st.mass_scale, plant.link_mass_scale),
        "viscous_error_max": max(rel(b, plant.friction.viscous_nm_s_rad)
                                 for b in st.viscous_nm_s_rad),
        "coulomb_error_max": max(rel(c, plant.friction.coulomb_nm) for c in st.coulomb_nm),
        "validation_rms_nm": {k: float(v) for k, v in val.items()},
        "validation_ratio_description": float(val["identified"] / val["description"]),
        "validation_ratio_nominal": float(val["identified"] / val["nominal"]),
        "validation_torque_rms_nm": validation,
    }


def identification_job(spec: IdentSpec) -> dict:
    """One Q5 cell (a sweep job): run, identify, compare with the truth."""
    log, scenario = excitation_log(spec)
    ident, validation = identify_log(log)
    return errors(ident, validation, scenario)


def identified_arm(out: Path, spec: IdentSpec) -> tuple[Path, dict]:
    """Identify the standard plant once; write ``identified_arm.toml`` and the scenario
    ``identified.toml`` (standard, controllers on the identified model) into ``out``."""
    from ama_pin.core.io import write_text_atomic
    from ama_pin.core.resources import SCENARIO_DIR
    from ama_pin.learned.identify import write_identified_description

    log, scenario = excitation_log(spec)
    ident, validation = identify_log(log)
    write_identified_description(ident, out / "identified_arm.toml")
    text = (SCENARIO_DIR / "standard.toml").read_text()
    text = text.replace('name = "standard"', 'name = "identified"').replace(
        'model = "nominal"', 'model = "identified"\nidentified_description = "identified_arm.toml"')
    path = write_text_atomic(out / "identified.toml", text)
    return path, errors(ident, validation, scenario)
