"""Equal tuning: the objective's rule, the settings it writes, a seeded search that finds a known
optimum on the training seeds only, the tuned settings stored under their key and shown by
`ama cache list`; and (slow) the shipped defaults are what `ama tune` gives."""

from __future__ import annotations

import json
import math

import pytest

from ama_pin.cli import main
from ama_pin.control.settings import ControllerSettings
from ama_pin.core.cache import ArtifactStore
from ama_pin.core.errors import MissingTunedSettings
from ama_pin.experiment import tuning
from ama_pin.experiment.scenario import load_scenario

HELD_OUT = set(range(200, 220))


def _metrics(rms=1e-3, last=1e-3, u=(1.0, 2.0, 3.0), du=(0.01, 0.02, 0.03), clamps=0,
             completed=True):
    return {"completed": completed, "rms_cartesian_m": rms, "rms_cartesian_last_1s_m": last,
            "max_abs_torque_nm": list(u), "max_abs_torque_step_nm": list(du),
            "backend_torque_clamps": clamps}


def test_run_cost_is_the_rms_unless_lost_or_beyond_what_the_motors_may_receive():
    """10 N·m and 0.05 N·m per step are the default limits: at them a run costs its RMS; a sent
    torque or step beyond them, a backend clamp, a last-second RMS over 50 mm or a stopped run
    cost the stated penalty."""
    s = ControllerSettings()
    assert tuning.run_cost(_metrics(), s) == 1e-3
    assert tuning.run_cost(_metrics(u=(10.0, 0, 0), du=(0.05, 0, 0)), s) == 1e-3
    for bad in (_metrics(u=(10.01, 0, 0)), _metrics(du=(0.0501, 0, 0)), _metrics(clamps=1),
                _metrics(last=0.051), _metrics(completed=False)):
        assert tuning.run_cost(bad, s) == tuning.PENALTY_M == 0.1


def test_every_trial_must_survive_the_margin_twin(monkeypatch):
    """A seed whose margin twin (5 ms more delay, torque constant × 1.1) is lost adds the
    penalty; a surviving twin adds nothing whatever its RMS. A bowl whose optimum loses the
    twin: the search settles where it survives."""
    scenario = load_scenario("standard")
    twin = tuning.margin_scenario(scenario)
    assert twin.plant.input_delay_s == pytest.approx(scenario.plant.input_delay_s + 0.005)
    assert twin.plant.torque_gain == pytest.approx(scenario.plant.torque_gain * 1.1)
    s = ControllerSettings()
    assert tuning.margin_cost(_metrics(rms=0.04, last=0.049), s) == 0.0
    assert tuning.margin_cost(_metrics(last=0.051), s) == tuning.PENALTY_M
    assert tuning.margin_cost(_metrics(u=(10.01, 0, 0)), s) == tuning.PENALTY_M

    def cost(job):   # the bowl of _bowl, its bottom at 17 rad/s; the twin lost above 12 rad/s
        controller, seed, settings, margin = job
        w = settings.pid.bandwidth_rad_s
        if margin:
            return tuning.PENALTY_M if w > 12.0 else 0.0
        return 1e-3 * (1.0 + math.log(w / 17.0) ** 2)

    monkeypatch.setattr(tuning, "_run_one", cost)
    result = tuning.tune(scenario, "pid", 30)
    w = dict(result.overrides)["pid.bandwidth_rad_s"]
    assert 10.0 <= w <= 12.0
    assert result.training_cost_m == pytest.approx(1e-3 * (1.0 + math.log(w / 17.0) ** 2))


def test_overrides_set_the_fields_a_scenario_would():
    """A scalar on a per-joint field sets the three joints; the horizon sets Np and blocks that
    sum to it; the base settings are not changed."""
    base = ControllerSettings()
    s = tuning.with_overrides(base, (("ofmpc.weight_q", 5e3), ("mpc_rbf.horizon", 40),
                                     ("pid.bandwidth_rad_s", 14.0),
                                     ("ofmpc.bandwidth_hz", (1.0, 2.0, 3.0))))
    assert s.ofmpc.weight_q == (5e3, 5e3, 5e3) and s.ofmpc.bandwidth_hz == (1.0, 2.0, 3.0)
    assert s.mpc_rbf.prediction_steps == 40 and sum(s.mpc_rbf.move_blocks) == 40
    assert s.mpc == base.mpc
    assert s.pid.bandwidth_rad_s == 14.0
    assert base == ControllerSettings()
    for steps, blocks in tuning.HORIZONS.items():
        assert sum(blocks) == steps and len(blocks) == len(base.mpc.move_blocks)


def _bowl(seen):
    """A known optimum in place of the runs: ω* = 17 rad/s, the filter at 30 Hz."""
    def cost(job):
        controller, seed, settings, margin = job
        seen.append(seed)
        if margin:
            return 0.0
        w, f = settings.pid.bandwidth_rad_s, settings.pid.velocity_filter_hz
        return 1e-3 * (1.0 + math.log(w / 17.0) ** 2 + 0.1 * math.log(f / 30.0) ** 2)
    return cost


def test_tpe_search_finds_a_known_optimum_on_training_seeds_only(monkeypatch):
    """On a bowl with its bottom at ω = 17 rad/s the seeded search ends within 15 % of it, better
    than its documented start (ω = 10 rad/s, 20 Hz) and the defaults, with the same result
    twice; the search sees the training seeds,
    the selection only the selection seeds, neither a held-out seed."""
    seen: list[int] = []
    monkeypatch.setattr(tuning, "_run_one", _bowl(seen))
    scenario = load_scenario("standard")
    first = tuning.tune(scenario, "pid", 30)
    w = dict(first.overrides)["pid.bandwidth_rad_s"]
    assert abs(w / 17.0 - 1.0) < 0.15
    assert first.training_cost_m < first.start_training_cost_m
    assert first.history[0] == pytest.approx(1e-3 * (1 + math.log(10 / 17) ** 2
                                                     + 0.1 * math.log(20 / 30) ** 2))
    assert set(seen) == set(tuning.TRAINING_SEEDS) | set(tuning.SELECTION_SEEDS)
    assert not set(seen) & HELD_OUT and not set(tuning.TRAINING_SEEDS) & set(tuning.SELECTION_SEEDS)
    assert tuning.tune(scenario, "pid", 30) == first


def test_tuned_settings_are_stored_under_their_key_and_listed(monkeypatch, tmp_path, capsys):
    """find_or_tune searches once per (arm, scenario, controller, budget): the second call finds
    the stored result; another budget is another key; `ama cache list` shows the kind."""
    monkeypatch.setenv("AMA_CACHE_DIR", str(tmp_path))
    calls = []
    monkeypatch.setattr(tuning, "_run_one", lambda job: calls.append(job) or 2e-3)
    scenario = load_scenario("standard")
    a = tuning.find_or_tune(scenario, "pid", 3)
    n = len(calls)
    assert tuning.find_or_tune(scenario, "pid", 3) == a and len(calls) == n
    tuning.find_or_tune(scenario, "pid", 4)
    assert len(calls) > n
    assert len(ArtifactStore().entries("tuned")) == 2
    with pytest.raises(MissingTunedSettings, match="find_or_tune"):
        tuning.find_or_tune(scenario, "ofmpc", 3, train=False)
    assert main(["cache", "list", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert "tuned" in json.dumps(listed)


def test_ama_tune_model_tunes_on_that_model_under_its_own_key(monkeypatch, tmp_path, capsys):
    """`ama tune --model full`: the runs see the full model; the result is stored under the
    scenario with that model (what `ama run --model full --tuned` finds), not the nominal one."""
    from ama_pin.experiment.scenario import with_controller_model

    monkeypatch.setenv("AMA_CACHE_DIR", str(tmp_path))
    models = []

    def run_one(job):
        models.append(tuning._WORKER["scenario"].controller.model)
        return 2e-3
    monkeypatch.setattr(tuning, "_run_one", run_one)
    assert main(["tune", "--controller", "pid", "--model", "full", "--trials", "2",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["controller"] == "pid"
    assert set(models) == {"full"}
    scenario = load_scenario("standard")
    assert tuning.find_tuned(with_controller_model(scenario, "full"), "pid", 2) is not None
    assert tuning.find_tuned(scenario, "pid", 2) is None


def test_cli_refuses_what_cannot_be_tuned(capsys):
    """The paper's plain MPC is not tuned (it is the paper's row); --trials needs --tuned."""
    assert main(["tune", "--controller", "mpc"]) == 2
    assert "invalid choice" in capsys.readouterr().err
    assert main(["run", "--trials", "5", "--no-figures"]) == 2


def test_run_tuned_without_stored_settings_names_ama_tune(monkeypatch, tmp_path, capsys):
    """`ama run --tuned --no-train` with nothing stored: exit 2 and the command that tunes."""
    monkeypatch.setenv("AMA_CACHE_DIR", str(tmp_path))
    assert main(["run", "--controller", "ofmpc", "--tuned", "--no-train", "--no-figures",
                 "--out", str(tmp_path / "out")]) == 2
    assert "ama tune --controller ofmpc --scenario standard --trials 40" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("controller", tuning.TUNABLE)
def test_shipped_defaults_are_what_ama_tune_gives_on_standard(controller):
    """The documented budget on `standard` returns the shipped defaults of every tunable
    controller (~2–5 min each), and the settings the shipped compensator was trained under are
    not among what it searches: the compensator's key is the shipped one."""
    from ama_pin.experiment.setup import resolve_settings, scenario_arm
    from ama_pin.experiment.compensators import compensator_key, shipped_compensator_path

    scenario = load_scenario("standard")
    tuned = tuning.tune(scenario, controller, tuning.DEFAULT_TRIALS, workers=2)
    defaults = ControllerSettings()
    assert tuned.settings(defaults) == defaults
    arm = scenario_arm(scenario)
    settings = tuned.settings(resolve_settings(scenario, arm))
    assert shipped_compensator_path(compensator_key(scenario, arm, settings), scenario,
                                    arm) is not None
