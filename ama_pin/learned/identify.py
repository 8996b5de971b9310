"""``ama identify``: least squares on logged runs → an identified arm description.

Steps (docs/identify.md):

1. :func:`read_log` — the one function that reads a log (``.npz`` of ``ama excite`` or
   ``ama run``; an MCAP reader goes here too).
2. :func:`joint_derivatives` — q, q̇, q̈ from the encoder angles by a zero-phase Butterworth
   low-pass (``scipy.signal.filtfilt``, order 4, cut-off ``cutoff_hz``) and central differences;
   the torque passes through the same filter, so the filter's lag and attenuation are the same on
   both sides of τ = Y π.
3. The stacked regressor (with the base motion when the log carries it), friction columns, the
   base-parameter fit (prior-free: it says which base parameters the excitation leaves
   undetermined), and the physically consistent fit of ``settings.fit``: "consistent" (every
   body's π, log-Cholesky, the description as a prior of weight ``prior_relative_std``;
   :mod:`ama_pin.model.consistent_fit`) or "scale+payload" (one mass scale and a wrist payload;
   :func:`~ama_pin.model.identification.fit_structured`).
4. Validation on held-out data: the last log, or the last ``holdout_fraction`` of a single log.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ama_pin.core.errors import ConfigError
from ama_pin.core.io import write_text_atomic
from ama_pin.core.rms import rms
from ama_pin.model.description import Friction
from ama_pin.model.description_writer import description_toml
from ama_pin.model.dynamics import NominalDynamics
from ama_pin.model.consistent_fit import (DEFAULT_PRIOR_RELATIVE_STD, ConsistentFit,
                                          fit_consistent, pseudo_inertia)
from ama_pin.model.description import Body
from ama_pin.model.identification import (PAYLOAD_RADIUS_M, Regressor, base_parameters,
                                          fit_structured, friction_columns, inertial_parameters,
                                          link_inertials, payload_parameters,
                                          physically_consistent, strongest_tone, tone_columns,
                                          unexcited_parameters, weighted_least_squares,
                                          LinearFit)
from ama_pin.model.robot import Arm, load_arm

FITS = ("consistent", "scale+payload")
"""The physically consistent fits ``ama identify --fit`` offers (docs/identify.md)."""

__all__ = ["FITS", "IdentificationLog", "read_log", "IdentifySettings", "joint_derivatives", "Samples",
           "prepare", "Identification", "find_disturbance_tones", "identify", "validation_rms",
           "identified_bodies", "write_identified_description", "identify_logs"]


@dataclass(frozen=True)
class IdentificationLog:
    """What identification reads from a run's log.

    Attributes:
        t_s: (N,) control instants [s] (uniform).
        q_rad: (N, 3) measured joint angles [rad].
        tau_nm: (N, 3) torque sent; τ_k is held over [t_k, t_{k+1}) [N·m].
        base_q, base_v, base_a: (N, 7), (N, 6), (N, 6) the drone base's motion, or None.
        source: the file.
    """

    t_s: np.ndarray
    q_rad: np.ndarray
    tau_nm: np.ndarray
    base_q: np.ndarray | None
    base_v: np.ndarray | None
    base_a: np.ndarray | None
    source: str


def read_log(path: str | Path) -> IdentificationLog:
    """Read a run's log (``.npz`` of ``ama excite`` / ``ama run``).

    Raises:
        ConfigError: a missing file, an unknown format or a log without the needed arrays.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError("LOG", f"no such file: {path}", "argument")
    if path.suffix != ".npz":
        raise ConfigError("LOG", f"expected an .npz log (ama excite / ama run), got {path.name}",
                          "argument")
    with np.load(path) as data:
        missing = [k for k in ("t_s", "q_meas_rad", "tau_sent_nm") if k not in data]
        if missing:
            raise ConfigError("LOG", f"{path}: missing arrays {missing}", "argument")
        has_base = all(k in data for k in ("base_pose_xyz_quat", "base_velocity",
                                           "base_acceleration"))
        base = [np.asarray(data[k], float) for k in ("base_pose_xyz_quat", "base_velocity",
                                                      "base_acceleration")] if has_base else [None] * 3
        t, q, tau = (np.asarray(data[k], float) for k in ("t_s", "q_meas_rad", "tau_sent_nm"))
    if len(t) < 50:
        raise ConfigError("LOG", f"{path}: {len(t)} samples, expected at least 50", "argument")
    return IdentificationLog(t, q, tau, *base, str(path))


@dataclass(frozen=True)
class IdentifySettings:
    """Settings of the identification (docs/identify.md gives the reasons for the defaults).

    Attributes:
        cutoff_hz: cut-off of the zero-phase low-pass on q and τ [Hz].
        filter_order: Butterworth order (filtfilt doubles it).
        trim_s: dropped at both ends of each log (filter transients) [s].
        coulomb_smoothing_rad_s: ε of the friction model tanh(q̇/ε) [rad/s].
        holdout_fraction: with one log, the last part held out for validation.
        base_motion: use the logged base motion in the regressor (False: assume a static base).
        correlation_s: residual correlation counted in the standard deviations [s] (Newey–West;
            the wind and the low-pass make the residuals coloured; 0: white assumed).
        disturbance_tones: at most this many narrowband disturbance torques (sinusoids of
            unknown frequency, amplitude and phase per joint and log: the wind) are found in the
            residual and fitted alongside the parameters (0: none; docs/identify.md).
        tone_threshold: a residual spectral peak counts as a tone when its power is at least
            this multiple of the median power in the search band.
        tone_min_hz: lowest tone frequency searched [Hz] (slower disturbances cannot be told
            from a drift on a log of a few seconds; the highest is ``cutoff_hz``).
        fit: "consistent" (every body, the default) or "scale+payload" (:data:`FITS`).
        prior_relative_std: ρ, the weight of the description as a prior in the consistent fit
            (:mod:`ama_pin.model.consistent_fit`).
        unexcited_relative_std: a base parameter whose prior-free standard deviation exceeds
            this fraction of its size is reported as not seen by the excitation.
    """

    cutoff_hz: float = 4.0
    filter_order: int = 4
    trim_s: float = 0.5
    coulomb_smoothing_rad_s: float = 0.01
    holdout_fraction: float = 0.25
    base_motion: bool = True
    correlation_s: float = 2.0
    disturbance_tones: int = 4
    tone_threshold: float = 50.0
    tone_min_hz: float = 0.2
    fit: str = "consistent"
    prior_relative_std: float = DEFAULT_PRIOR_RELATIVE_STD
    unexcited_relative_std: float = 0.1

    def __post_init__(self):
        if self.fit not in FITS:
            raise ConfigError("fit", f"expected one of {', '.join(FITS)}, got {self.fit!r}",
                              "argument")
        if not (self.prior_relative_std > 0 and np.isfinite(self.prior_relative_std)):
            raise ConfigError("prior_relative_std", f"expected a relative standard deviation "
                              f"> 0, got {self.prior_relative_std}", "argument")


def _lowpass(x: np.ndarray, dt_s: float, cutoff_hz: float, order: int) -> np.ndarray:
    nyquist = 0.5 / dt_s
    if not 0 < cutoff_hz < nyquist:
        raise ConfigError("cutoff_hz", f"expected a cut-off in (0, {nyquist:g}) Hz, got "
                          f"{cutoff_hz}", "argument")
    from scipy.signal import butter, filtfilt  # kept off the run path's imports
    b, a = butter(order, cutoff_hz / nyquist)
    return filtfilt(b, a, x, axis=0)


def joint_derivatives(t_s: np.ndarray, q_rad: np.ndarray, cutoff_hz: float = 4.0,
                      order: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, q̇, q̈) (N, n) from sampled encoder angles: zero-phase low-pass, central differences."""
    dt = float(t_s[1] - t_s[0])
    qf = _lowpass(np.asarray(q_rad, float), dt, cutoff_hz, order)
    dq = np.gradient(qf, dt, axis=0, edge_order=2)
    ddq = np.gradient(dq, dt, axis=0, edge_order=2)
    return qf, dq, ddq


@dataclass(frozen=True)
class Samples:
    """Filtered samples ready for the regressor (arrays (N, ·); base arrays or None)."""

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    base_q: np.ndarray | None
    base_v: np.ndarray | None
    base_a: np.ndarray | None
    dt_s: float = 0.0  # sample spacing [s] (0: unknown)
    t_s: np.ndarray | None = None  # (N,) time of each sample in its log [s]
    segment: np.ndarray | None = None  # (N,) index of the log each sample comes from
    friction: np.ndarray | None = None  # (N, n, 2n) friction columns, low-passed like τ

    def __len__(self) -> int:
        return len(self.q)

    def part(self, index) -> "Samples":
        """The samples at ``index`` (a slice or an index array)."""
        pick = (lambda a: None if a is None else a[index])
        return Samples(*(pick(getattr(self, f)) for f in
                         ("q", "dq", "ddq", "tau", "base_q", "base_v", "base_a")), self.dt_s,
                       pick(self.t_s), pick(self.segment), pick(self.friction))

    @staticmethod
    def join(parts: list["Samples"]) -> "Samples":
        """Concatenate (the base arrays only if every part has them)."""
        def cat(name):
            arrays = [getattr(p, name) for p in parts]
            return None if any(a is None for a in arrays) else np.concatenate(arrays)
        segments, first = [], 0  # every part's logs keep their own indices
        for p in parts:
            seg = np.zeros(len(p), int) if p.segment is None else np.asarray(p.segment, int)
            segments.append(seg + first)
            first += int(seg.max()) + 1 if len(seg) else 1
        return Samples(*(cat(f) for f in ("q", "dq", "ddq", "tau", "base_q", "base_v", "base_a")),
                       parts[0].dt_s, cat("t_s"), np.concatenate(segments), cat("friction"))


def prepare(log: IdentificationLog, settings: IdentifySettings) -> Samples:
    """Filter one log (:func:`joint_derivatives`; τ at the centre of the differences, filtered
    alike) and drop ``trim_s`` at both ends."""
    dt = float(log.t_s[1] - log.t_s[0])
    q, dq, ddq = joint_derivatives(log.t_s, log.q_rad, settings.cutoff_hz, settings.filter_order)
    tau = log.tau_nm.copy()
    tau[1:] = 0.5 * (log.tau_nm[1:] + log.tau_nm[:-1])  # held torques on both sides of t_k
    tau = _lowpass(tau, dt, settings.cutoff_hz, settings.filter_order)
    # every column must be the low-pass of its value at the true state, like τ: the viscous
    # column q̇ is (q̇ of the filtered angles), but the Coulomb column tanh(q̇/ε) is a step at each
    # reversal — of the filtered velocity it stays a step while the filtered torque's is smoothed,
    # an error of opposite signs on both sides of the reversal that the viscous column would
    # absorb. So the Coulomb columns pass through the same low-pass.
    n = q.shape[1]
    friction = friction_columns(dq, settings.coulomb_smoothing_rad_s).reshape(len(q), n, 2 * n)
    friction[:, :, n:] = _lowpass(friction[:, :, n:].reshape(len(q), -1), dt, settings.cutoff_hz,
                                  settings.filter_order).reshape(len(q), n, n)
    k = int(round(settings.trim_s / dt))
    keep = slice(k, len(q) - k)
    use_base = settings.base_motion and log.base_q is not None
    base = [b[keep] if use_base else None for b in (log.base_q, log.base_v, log.base_a)]
    return Samples(q[keep], dq[keep], ddq[keep], tau[keep], *base, dt, log.t_s[keep],
                   np.zeros(len(q[keep]), int), friction[keep])


@dataclass
class Identification:
    """The result of :func:`identify` (see the module docstring)."""

    arm: Arm
    settings: IdentifySettings
    basis: object
    base_fit: object
    structured: object
    pi_description: np.ndarray
    pi_payload_unit: np.ndarray
    base_offset_note: str
    n_samples: int
    disturbance_tones_hz: list = field(default_factory=list)
    consistent: ConsistentFit | None = None

    def rigid_parameters(self) -> np.ndarray:
        """The identified π of the chosen fit (physically consistent)."""
        return self.consistent.pi if self.consistent is not None else self.structured.pi

    def friction(self) -> tuple[np.ndarray, np.ndarray]:
        """(viscous b [N·m·s/rad], Coulomb c [N·m]) per joint of the chosen fit."""
        fit = self.consistent if self.consistent is not None else self.structured
        return fit.viscous_nm_s_rad, fit.coulomb_nm

    def unexcited(self) -> list[dict]:
        """The base parameters this excitation leaves undetermined
        (:func:`~ama_pin.model.identification.unexcited_parameters`)."""
        return unexcited_parameters(self.basis, self.base_fit.std, self.pi_description,
                                    self.settings.unexcited_relative_std)


def _matrices(reg: Regressor, s: Samples, eps: float):
    y = reg.stacked(s.q, s.dq, s.ddq, s.base_q, s.base_v, s.base_a)
    fr = (friction_columns(s.dq, eps) if s.friction is None
          else s.friction.reshape(-1, s.friction.shape[2]))
    return y, fr, s.tau.reshape(-1)


def _refine_tones(a: np.ndarray, tau: np.ndarray, train: Samples, freqs: list[float],
                  sigma_nm: np.ndarray, n: int) -> list[float]:
    """Each tone's frequency moved (within ±0.5 / log length) to where the whole fit — the
    parameters refitted with all the tones — leaves the least weighted residual, one tone at a
    time, twice over (the spectral peak of a residual is pulled by what the parameters absorbed
    of the disturbance; the joint fit is not)."""
    from scipy.optimize import minimize_scalar  # kept off the run path's imports
    weights = np.tile(1.0 / sigma_nm, len(tau) // n)
    aw, bw = a * weights[:, None], tau * weights
    longest = max(float(np.ptp(train.t_s[train.segment == g])) for g in np.unique(train.segment))
    half = 0.5 / max(longest, 1e-9)

    def rss(trial):
        cols = np.hstack([aw, tone_columns(train.t_s, train.segment, trial, n) * weights[:, None]])
        x = np.linalg.lstsq(cols, bw, rcond=None)[0]
        return float(np.sum((bw - cols @ x) ** 2))

    freqs = list(freqs)
    for _ in range(2):
        for i, f0 in enumerate(list(freqs)):
            best = minimize_scalar(lambda f: rss(freqs[:i] + [f] + freqs[i + 1:]),
                                   bounds=(f0 - half, f0 + half), method="bounded",
                                   options={"xatol": 1e-6})
            freqs[i] = float(best.x)
    return freqs


def find_disturbance_tones(a: np.ndarray, tau: np.ndarray, lower: np.ndarray, train: Samples,
                           settings: IdentifySettings, n: int = 3
                           ) -> tuple[list[float], LinearFit]:
    """The narrowband disturbance torques in the residual of the fit ``a x ≈ tau`` (x ≥
    ``lower``), strongest first: find the residual's strongest tone, add its sinusoids
    (:func:`tone_columns`) to the fit, refit, repeat — at most ``settings.disturbance_tones``
    times, until no tone stands ``settings.tone_threshold`` × above the residual's median
    spectrum. Returns (frequencies [Hz], the last fit)."""
    freqs: list[float] = []
    fit = weighted_least_squares(a, tau, n, lower=lower, lag=0)
    if settings.disturbance_tones <= 0 or train.t_s is None or train.segment is None:
        return freqs, fit
    band = (settings.tone_min_hz, settings.cutoff_hz)
    for _ in range(settings.disturbance_tones):
        extra = tone_columns(train.t_s, train.segment, freqs, n)
        aa = np.hstack([a, extra])
        residual = ((tau - aa @ fit.values).reshape(-1, n)) / fit.joint_sigma_nm
        f = strongest_tone(residual, train.t_s, train.segment, train.dt_s, band,
                           settings.tone_threshold)
        if f is None or any(abs(f - g) < 0.5 / (train.dt_s * len(train)) for g in freqs):
            break
        freqs.append(f)
        freqs = _refine_tones(a, tau, train, freqs, fit.joint_sigma_nm, n)
        extra = tone_columns(train.t_s, train.segment, freqs, n)
        fit = weighted_least_squares(np.hstack([a, extra]), tau, n, lower=np.concatenate(
            [lower, np.full(extra.shape[1], -np.inf)]), lag=0)
    return freqs, fit


def identify(train: Samples, arm: Arm, settings: IdentifySettings) -> Identification:
    """Base-parameter and structured fits on ``train``, with the disturbance tones found in the
    structured fit's residual (:func:`find_disturbance_tones`) fitted alongside both."""
    reg = Regressor(arm.model)
    basis = base_parameters(arm.model)
    y, fr, tau = _matrices(reg, train, settings.coulomb_smoothing_rad_s)
    pi_desc = inertial_parameters(arm.model)
    wrist = arm.model.frames[arm.wrist_frame_id]
    pi_pay = np.zeros_like(pi_desc)
    j = wrist.parentJoint
    pi_pay[10 * (j - 1):10 * j] = payload_parameters(wrist.placement)
    y_i, y_d = y[:, basis.independent], y[:, basis.dependent]
    # with a moving base, Y_d ≠ Y_i K: the dependent parameters' extra torque is taken at the
    # description's values (exact without base motion, second order in the error otherwise)
    offset = (y_d - y_i @ basis.combination) @ pi_desc[basis.dependent]
    lag = int(round(settings.correlation_s / train.dt_s)) if train.dt_s > 0 else 0
    structured_a = np.column_stack([y @ pi_desc, y @ pi_pay, fr])
    tones, _ = find_disturbance_tones(structured_a, tau, np.zeros(structured_a.shape[1]), train,
                                      settings)
    nuisance = (tone_columns(train.t_s, train.segment, tones) if tones
                else np.zeros((len(tau), 0)))
    base_fit = weighted_least_squares(np.hstack([y_i, fr, nuisance]), tau - offset, lag=lag)
    structured = fit_structured(y, fr, tau, pi_desc, pi_pay, lag=lag, nuisance=nuisance)
    consistent = (fit_consistent(y, fr, tau, pi_desc, settings.prior_relative_std,
                                 nuisance=nuisance) if settings.fit == "consistent" else None)
    note = ("floating-base regressor with the logged base motion" if train.base_q is not None
            else "static base assumed (the log carries no base motion)")
    return Identification(arm, settings, basis, base_fit, structured, pi_desc, pi_pay, note,
                          len(train), tones, consistent)


def validation_rms(ident: Identification, s: Samples) -> dict[str, list[float]]:
    """Torque-prediction RMS per joint [N·m] on ``s``: the identified model (the chosen fit),
    the scale + payload fit, the base-parameter model, the description's full model and the
    paper's nominal model."""
    reg = Regressor(ident.arm.model)
    y, fr, tau = _matrices(reg, s, ident.settings.coulomb_smoothing_rad_s)
    st, basis = ident.structured, ident.basis
    friction = np.concatenate([st.viscous_nm_s_rad, st.coulomb_nm])
    offset = (y[:, basis.dependent] - y[:, basis.independent] @ basis.combination) \
        @ ident.pi_description[basis.dependent]
    nominal = NominalDynamics.from_description(ident.arm.description)
    tau_nominal = np.concatenate([nominal.inverse_dynamics(s.q[k], s.dq[k], s.ddq[k])
                                  for k in range(len(s))])
    predictions = {
        "identified": y @ ident.rigid_parameters() + fr @ np.concatenate(ident.friction()),
        "scale_payload": y @ st.pi + fr @ friction,
        "base_parameters": np.hstack([y[:, basis.independent], fr])
        @ ident.base_fit.values[:basis.rank + fr.shape[1]] + offset,
        "description": y @ ident.pi_description,
        "nominal": tau_nominal,
    }
    return {k: rms((p - tau).reshape(-1, 3), axis=0).tolist()
            for k, p in predictions.items()}


def identified_bodies(ident: Identification) -> tuple[Body, ...]:
    """The bodies of the identified description.

    Consistent fit: one ``custom`` body per link j = 1…n with the identified mass, centre of
    mass and inertia of π_j, the description's bodies of those links kept as pictures (mass 0).
    The locked wrist links keep the description's bodies (every link needs a mass), and the
    last link's body is π_n less theirs (the 3-DOF model merges them into body n), the wrist
    bodies' masses scaled down where that difference would not be consistent (a wrist lighter
    than the description's). Scale + payload: the description's bodies with masses × s, plus
    the payload sphere on the wrist link.
    """
    desc = ident.arm.description
    if ident.consistent is not None:
        return _consistent_bodies(desc, ident.consistent.pi)
    s = ident.structured.mass_scale
    bodies = [replace(b, mass_kg=b.mass_kg * s, inertia_kg_m2=b.inertia_kg_m2 * s)
              for b in desc.bodies]
    wrist_link = desc.actuated_joints + 1
    m_p = ident.structured.payload_kg
    template = next(b for b in desc.bodies if b.shape == "sphere")
    payload = replace(template, name="identified_payload", link=wrist_link, shape="sphere",
                      mass_kg=m_p, com_m=(0.0, 0.0, 0.0),
                      inertia_kg_m2=0.4 * m_p * PAYLOAD_RADIUS_M**2 * np.eye(3),
                      visual={"radius_m": PAYLOAD_RADIUS_M}, color=(0.9, 0.1, 0.1, 1.0))
    return tuple(bodies + [payload])


def _body_parameters(b: Body) -> np.ndarray:
    """π (10,) of one description body in its link's frame."""
    import pinocchio as pin

    return pin.Inertia(b.mass_kg, np.asarray(b.com_m, float),
                       np.asarray(b.inertia_kg_m2, float)).toDynamicParameters()


def _consistent_bodies(desc, pi: np.ndarray) -> tuple[Body, ...]:
    n = desc.actuated_joints
    pi = np.asarray(pi, float).copy()
    wrist = [b for b in desc.bodies if b.link > n and b.mass_kg > 0]
    if wrist:
        arm = load_arm(desc.source) if desc.source else load_arm()
        own = sum((_body_parameters(b) for b in desc.bodies if b.link == n and b.mass_kg > 0),
                  np.zeros(10))
        pi_wrist = inertial_parameters(arm.model)[10 * (n - 1):] - own  # in link n's frame
        j_fit, j_wrist = pseudo_inertia(pi[10 * (n - 1):]), pseudo_inertia(pi_wrist)
        root = np.linalg.cholesky(j_fit)
        inv = np.linalg.inv(root)
        largest = float(np.linalg.eigvalsh(inv @ j_wrist @ inv.T)[-1])  # J_fit − λ J_w ≻ 0 ⇔ λ < 1/largest
        factor = 1.0 if largest < 0.5 else min(1.0, 0.5 / largest)
        pi[10 * (n - 1):] -= factor * pi_wrist
        wrist = [replace(b, mass_kg=b.mass_kg * factor, inertia_kg_m2=b.inertia_kg_m2 * factor)
                 for b in wrist]
    pictures = [replace(b, mass_kg=0.0, inertia_kg_m2=np.zeros((3, 3)))
                for b in desc.bodies if b.link <= n or b.mass_kg <= 0]
    fitted = [Body(f"identified_link{j}", j, "custom", mass, tuple(float(c) for c in com),
                   0.5 * (inertia + inertia.T), {"radius_m": 0.015}, (0.9, 0.1, 0.1, 0.5))
              for j, (mass, com, inertia) in enumerate(link_inertials(pi), start=1)]
    return tuple(pictures + wrist + fitted)


def write_identified_description(ident: Identification, path: str | Path, logs=()) -> Path:
    """Write the identified arm description (TOML) atomically."""
    st = ident.structured
    viscous, coulomb = ident.friction()
    friction = Friction(tuple(float(v) for v in viscous), tuple(float(c) for c in coulomb),
                        ident.settings.coulomb_smoothing_rad_s)
    if ident.consistent is not None:
        fit_lines = [
            "Every link's mass, centre of mass and inertia fitted on its own (physically "
            "consistent: log-Cholesky",
            f"pseudo-inertia), the base description as a prior of relative standard deviation "
            f"{ident.consistent.prior_relative_std:g};",
            "the identified_link bodies carry the masses, the description's bodies are kept "
            "as pictures (mass 0)."]
    else:
        fit_lines = [
            f"Mass scale s = {st.mass_scale:.5f} ± {st.std[0]:.5f} on every body of the "
            "description;",
            f"payload {st.payload_kg:.5f} ± {st.std[1]:.5f} kg at the wrist centre "
            f"(sphere, radius {PAYLOAD_RADIUS_M} m)."]
    header = "\n".join([
        f"Identified by `ama identify` from {', '.join(Path(p).name for p in logs) or 'logs'}.",
        f"Base description: {Path(ident.arm.description.source).name} "
        f"(sha256 {ident.arm.description.sha256[:16]}).", *fit_lines,
        f"Regressor: {ident.base_offset_note}; {ident.n_samples} samples.",
        "docs/identify.md explains the fit; standard deviations: Newey–West, residuals "
        f"correlated up to {st.fit.correlation_lag} samples (0: white)."])
    text = description_toml(ident.arm.description, identified_bodies(ident), friction, header)
    return write_text_atomic(path, text)


def split_logs(logs: list[IdentificationLog], settings: IdentifySettings):
    """(training samples, held-out samples, how it was split)."""
    prepared = [prepare(log, settings) for log in logs]
    if len(prepared) >= 2:
        return (Samples.join(prepared[:-1]), prepared[-1],
                f"held out: the last log ({Path(logs[-1].source).name})")
    only = prepared[0]
    if not 0 < settings.holdout_fraction < 1:
        raise ConfigError("holdout_fraction", f"expected a fraction in (0, 1), got "
                          f"{settings.holdout_fraction}", "argument")
    cut = int(round(len(only) * (1 - settings.holdout_fraction)))
    return (only.part(slice(0, cut)), only.part(slice(cut, None)),
            f"held out: the last {settings.holdout_fraction:.0%} of {Path(logs[0].source).name}")


def identify_logs(paths, out_path: str | Path | None = None, arm: Arm | None = None,
                  settings: IdentifySettings | None = None, overwrite: bool = False) -> dict:
    """Identify from the logs at ``paths``, validate, write the description; a JSON-able report.

    Args:
        out_path: the description to write (None: none). It is the user's file: an existing
            one is replaced only with ``overwrite``.

    Raises:
        ConfigError: unreadable logs, bad settings, an existing ``out_path`` without
            ``overwrite``, an inconsistent result.
    """
    if out_path is not None and Path(out_path).exists() and not overwrite:
        raise ConfigError("out", f"{out_path} exists: expected a new file (or overwrite=True)",
                          "argument")
    settings = settings or IdentifySettings()
    arm = arm or load_arm()
    logs = [read_log(p) for p in paths]
    if not logs:
        raise ConfigError("LOG", "expected at least one log", "argument")
    train, held_out, split = split_logs(logs, settings)
    ident = identify(train, arm, settings)
    problems = physically_consistent(ident.rigid_parameters())
    if problems:
        raise ConfigError("identification", "; ".join(problems), "result")
    st, bf, basis = ident.structured, ident.base_fit, ident.basis
    written = str(write_identified_description(ident, out_path, paths)) if out_path else None
    expressions = basis.expressions()
    n_base = basis.rank
    pi = ident.rigid_parameters()
    pi_std = ident.consistent.pi_std if ident.consistent is not None else st.pi_std
    report = {
        "logs": [str(p) for p in paths], "split": split, "regressor": ident.base_offset_note,
        "n_training_samples": len(train), "n_validation_samples": len(held_out),
        "settings": settings.__dict__, "fit": settings.fit,
        "structured": {
            "mass_scale": {"value": st.mass_scale, "std": float(st.std[0])},
            "payload_kg": {"value": st.payload_kg, "std": float(st.std[1])},
            "viscous_nm_s_rad": {"value": st.viscous_nm_s_rad.tolist(), "std": st.std[2:5].tolist()},
            "coulomb_nm": {"value": st.coulomb_nm.tolist(), "std": st.std[5:8].tolist()},
            "active_bounds": list(st.fit.active_bounds),
            "condition": st.fit.condition,
            "std_white": st.fit.std_white[:8].tolist(),
            "std_correlation_lag_samples": st.fit.correlation_lag,
        },
        "base_parameters": [{"expression": e, "value": float(v), "std": float(s)}
                            for e, v, s in zip(expressions, bf.values[:n_base], bf.std[:n_base])],
        "base_friction": {"viscous_nm_s_rad": {"value": bf.values[n_base:n_base + 3].tolist(),
                                               "std": bf.std[n_base:n_base + 3].tolist()},
                          "coulomb_nm": {"value": bf.values[n_base + 3:n_base + 6].tolist(),
                                         "std": bf.std[n_base + 3:n_base + 6].tolist()}},
        "disturbance_tones_hz": ident.disturbance_tones_hz,
        "unidentifiable": basis.unidentifiable(),
        "unexcited": ident.unexcited(),
        "inertial_parameters": [{"name": n, "value": float(v), "std": float(s)} for n, v, s in
                                zip(basis.names, pi, pi_std)],
        "bodies": [{"link": j, "mass_kg": m, "com_m": c.tolist(), "inertia_kg_m2": i.tolist()}
                   for j, (m, c, i) in enumerate(link_inertials(pi), start=1)],
        "consistent": None if ident.consistent is None else {
            "prior_relative_std": ident.consistent.prior_relative_std,
            "viscous_nm_s_rad": {"value": ident.consistent.viscous_nm_s_rad.tolist(),
                                 "std": ident.consistent.friction_std[:3].tolist()},
            "coulomb_nm": {"value": ident.consistent.coulomb_nm.tolist(),
                           "std": ident.consistent.friction_std[3:6].tolist()},
            "prior_cost": ident.consistent.prior_cost, "converged": ident.consistent.converged},
        "training_residual_rms_nm": {"identified": (ident.consistent or st.fit).residual_rms_nm
                                     .tolist(), "scale_payload": st.fit.residual_rms_nm.tolist(),
                                     "base_parameters": bf.residual_rms_nm.tolist()},
        "validation_torque_rms_nm": validation_rms(ident, held_out),
        "description_out": written,
    }
    return report
