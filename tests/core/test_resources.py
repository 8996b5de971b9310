"""Where files live: package data is complete and the repository's urdf/ copy matches it; the
user cache follows $AMA_CACHE_DIR."""

from pathlib import Path

import pytest

from ama_pin.core import resources

REPO_URDF = Path(__file__).resolve().parents[2] / "urdf"


@pytest.mark.parametrize("name", ["ama_arm.toml", "ama.urdf", "motors.toml"])
def test_top_level_urdf_folder_is_the_same_as_the_package_data(name):
    """urdf/<name> (the user-facing copy) equals ama_pin/data/arm/<name> byte for byte."""
    assert (REPO_URDF / name).read_bytes() == (resources.ARM_DIR / name).read_bytes()


def test_builtin_scenarios_and_shipped_weights_are_package_data():
    """The built-in scenarios and the shipped weights sit in the package's data folder."""
    names = {p.stem for p in resources.SCENARIO_DIR.glob("*.toml")}
    assert {"standard", "full-model", "stress"} <= names
    assert resources.shipped_weights_path("ik_weights.npz").is_file()
    assert resources.shipped_weights_path("ik_weights.npz").parent == resources.PACKAGE_DATA


def test_user_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    """$AMA_CACHE_DIR wins; else $XDG_CACHE_HOME/ama-pin; else ~/.cache/ama-pin."""
    monkeypatch.setenv("AMA_CACHE_DIR", str(tmp_path / "c"))
    assert resources.user_cache_dir() == tmp_path / "c"
    monkeypatch.delenv("AMA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert resources.user_cache_dir() == tmp_path / "x" / "ama-pin"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "h"))
    assert resources.user_cache_dir() == tmp_path / "h" / ".cache" / "ama-pin"
