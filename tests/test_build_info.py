"""What was compiled is reported, and the CUDA sources were compiled wherever nvcc exists."""

import shutil

import sphcore


def test_build_info_fields():
    info = sphcore.build_info()
    assert info["version"] == sphcore.__version__
    assert info["openmp_threads"] >= 1
    assert set(info["precisions"]) == {"float32", "float64"}
    print(info)


def test_cuda_compiled_where_nvcc_exists():
    info = sphcore.build_info()
    if shutil.which("nvcc"):
        assert info["cuda_compiled"], info["cuda"]
        assert info["cuda"].startswith("compiled for sm_")
    else:
        assert not info["cuda_compiled"] and "not compiled" in info["cuda"]


def test_backends_report_why():
    b = sphcore.backends()
    assert b["cpu"]["usable"]
    assert isinstance(b["cuda"]["usable"], bool)
    if not b["cuda"]["usable"]:
        assert b["cuda"]["why"]
