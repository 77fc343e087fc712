"""Build of the optional compiled kernels; everything else is in pyproject.toml.

Both (arcollide/robot/_rigid.c: the observer's model terms;
arcollide/detect/_recurrences.c: the filters' recurrences) are optional: where
no C compiler is found the build goes on without them and arcollide runs its
numpy formulations, with the same results to rounding (arcollide/_compiled.py).
"""

from setuptools import Extension, setup

# the same rounding on every platform: no fused multiply-adds (arm64 would contract
# by default); no CPU-specific flags, so a wheel runs on every CPU of its platform
FLAGS = ["-O3", "-ffp-contract=off"]

setup(
    ext_modules=[
        Extension(
            "_arcollide_rigid",
            sources=[f"arcollide/robot/{name}.c" for name in ("_rigid", "_rigid_baseline", "_rigid_avx2")],
            depends=["arcollide/robot/_rigid.h", "arcollide/robot/_rigid_lanes.h"],
            extra_compile_args=FLAGS,
            optional=True,
        ),
        Extension(
            "_arcollide_recurrences", sources=["arcollide/detect/_recurrences.c"], extra_compile_args=FLAGS,
            optional=True,
        ),
    ]
)
