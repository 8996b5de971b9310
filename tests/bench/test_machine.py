"""The machine record of a benchmark report: CPU model and ISA flags read from /proc/cpuinfo."""

import json

from ama_pin.bench.machine import cpuinfo, machine_record

CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 7B13
flags\t\t: fpu sse sse2 ssse3 fma sse4_1 sse4_2 avx avx2 bmi2
processor\t: 1
model name\t: AMD EPYC 7B13
flags\t\t: fpu sse sse2 ssse3 fma sse4_1 sse4_2 avx avx2 bmi2
"""


def test_model_and_isa_flags_are_read_from_cpuinfo():
    """The first model name, and only the ISA flags that decide the SIMD kernels, in order."""
    info = cpuinfo(CPUINFO)
    assert info["model"] == "AMD EPYC 7B13"
    assert info["isa_flags"] == ["sse4_2", "avx", "avx2", "fma"]
    assert info["all_flags_count"] == 10


def test_avx512_is_reported_when_present():
    """An AVX-512 machine says so (the IK batch's float64 exp is vectorised there only)."""
    text = CPUINFO.replace("avx2 bmi2", "avx2 avx512f avx512dq avx512bw avx512vl bmi2")
    assert "avx512f" in cpuinfo(text)["isa_flags"]


def test_record_is_json_and_carries_the_load():
    """The record goes into bench.json as is: JSON-able, with three load averages."""
    rec = json.loads(json.dumps(machine_record()))
    assert len(rec["load_average_1_5_15min"]) == 3
    assert rec["cpus"] >= 1
