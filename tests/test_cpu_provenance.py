"""Every run records the CPU it ran on: its model and the vector extensions that set speed."""

import json
from pathlib import Path

from mbtrpo.provenance import cpu_description, package_versions

ICE_LAKE = """processor	: 0
model name	: Intel(R) Xeon(R) Platinum 8375C CPU @ 2.90GHz
flags		: fpu sse2 avx avx2 fma avx512f avx512dq avx512_vnni avx512_bitalg
processor	: 1
model name	: Intel(R) Xeon(R) Platinum 8375C CPU @ 2.90GHz
flags		: fpu sse2 avx avx2 fma avx512f avx512dq avx512_vnni avx512_bitalg
"""
SAPPHIRE_RAPIDS_FLAGS = (
    "avx avx2 fma avx_vnni avx512f avx512_vnni avx512_bf16 amx_bf16 amx_tile amx_int8"
)


def test_the_cpu_model_and_its_vector_extensions(tmp_path: Path) -> None:
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text(ICE_LAKE)
    assert cpu_description(cpuinfo) == (
        "Intel(R) Xeon(R) Platinum 8375C CPU @ 2.90GHz (avx, avx2, fma, avx512f, avx512_vnni)"
    )
    cpuinfo.write_text("model name : AMD EPYC 7B13\nflags : sse2 avx avx2 fma\n")
    assert cpu_description(cpuinfo) == "AMD EPYC 7B13 (avx, avx2, fma)"
    cpuinfo.write_text(
        f"model name : Intel(R) Xeon(R) Processor\nflags : {SAPPHIRE_RAPIDS_FLAGS}\n"
    )
    assert cpu_description(cpuinfo).endswith(
        "(avx, avx2, fma, avx_vnni, avx512f, avx512_vnni, avx512_bf16, amx_tile, amx_bf16, "
        "amx_int8)"
    )
    # No /proc/cpuinfo (macOS, a sandbox): the platform's name, never an error.
    assert cpu_description(tmp_path / "missing")


def test_every_run_records_this_cpu() -> None:
    assert json.loads(package_versions())["cpu"] == cpu_description()
