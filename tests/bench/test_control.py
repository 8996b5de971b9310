"""The control bench's sweep job: its scenario parsed once per content and process."""

import os

from ama_pin.bench.control import job_scenario
from ama_pin.experiment.scenario import load_scenario, resolve_scenario_path


def test_a_job_scenario_is_the_files_scenario_now(tmp_path):
    """The scenario a sweep job runs equals ``load_scenario`` of its file, by name or path;
    two files give their own; a file rewritten in place with the same size and time but other
    numbers gives the new ones (the per-process memo is keyed by the bytes, not the name)."""
    assert job_scenario("standard") == load_scenario("standard")
    text = resolve_scenario_path("standard").read_text()
    assert "amplitude_nm = 0.05" in text
    one, two = tmp_path / "one.toml", tmp_path / "two.toml"
    one.write_text(text)
    two.write_text(text.replace("amplitude_nm = 0.05", "amplitude_nm = 0.07"))
    assert job_scenario(str(one)) == load_scenario(one)
    assert job_scenario(str(two)) == load_scenario(two) != job_scenario(str(one))
    st = os.stat(one)
    with open(one, "r+b") as fh:
        fh.write(two.read_bytes())
    os.utime(one, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert os.stat(one).st_size == st.st_size and os.stat(one).st_mtime_ns == st.st_mtime_ns
    assert [w.amplitude_nm for w in job_scenario(str(one)).wind] == [
        w.amplitude_nm for w in load_scenario(two).wind]
