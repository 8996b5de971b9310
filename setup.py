"""The package's one compiled part: the plant's RK4 stages in C++ (``ama_pin/sim/_plant_rk4.cpp``).

Everything else about the package is in ``pyproject.toml``. The extension is optional: it is
built from Pinocchio's headers (header-only, nothing linked) with nanobind, both from the build
requirements; where a header or the compiler is missing, or the compilation fails, the build
goes on without it and the package runs the Python plant (``ama_pin.sim.compiled_plant`` says so
in one line).
"""

import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

SOURCE = "ama_pin/sim/_plant_rk4.cpp"


class _BuildExt(build_ext):
    """Adds nanobind's own source at compile time (setup() takes relative paths only); a
    failure here is caught like any other of the optional extension."""

    def build_extension(self, ext):
        import nanobind
        ext.sources = [*ext.sources, str(Path(nanobind.source_dir()) / "nb_combined.cpp")]
        super().build_extension(ext)


def _cmeel_include(marker: str):
    """The ``cmeel.prefix/include`` folder on ``sys.path`` that holds ``marker``, or None."""
    for entry in sys.path:
        include = Path(entry) / "cmeel.prefix" / "include"
        if (include / marker).is_file():
            return include
    return None


def _plant_extension() -> list:
    try:
        import nanobind
    except ImportError:
        print("ama-pin: nanobind is not installed: the compiled plant is not built",
              file=sys.stderr)
        return []
    pinocchio = _cmeel_include("pinocchio/config.hpp")
    eigen = _cmeel_include("eigen3/Eigen/Core")
    if pinocchio is None or eigen is None:
        print("ama-pin: Pinocchio's or Eigen's headers are not installed (libpinocchio, "
              "cmeel-eigen): the compiled plant is not built", file=sys.stderr)
        return []
    robin_map = Path(nanobind.include_dir()).parent / "ext" / "robin_map" / "include"
    return [Extension(
        "ama_pin.sim._plant_rk4",
        sources=[SOURCE],                 # + nanobind's, added by _BuildExt
        include_dirs=[nanobind.include_dir(), str(robin_map), str(pinocchio),
                      str(eigen / "eigen3")],
        define_macros=[("BOOST_MPL_LIMIT_LIST_SIZE", "30"), ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
                       ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
                       ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"), ("NDEBUG", None)],
        extra_compile_args=["-std=c++17", "-O3", "-g0", "-fvisibility=hidden",
                            "-fno-strict-aliasing"],
        language="c++",
        optional=True,    # a failed compilation is a warning: the Python plant runs
    )]


setup(ext_modules=_plant_extension(), cmdclass={"build_ext": _BuildExt})
