"""Build of the optional compiled observer kernel; everything else is in pyproject.toml.

The kernel (arcollide/robot/_rigid.c) is optional: where no C compiler is
found the build goes on without it and arcollide uses its numpy kernel, with
the same results (arcollide/robot/dynamics.py).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "_arcollide_rigid",
            sources=["arcollide/robot/_rigid.c"],
            # the same rounding on every platform: no fused multiply-adds (arm64 would
            # contract by default); no CPU-specific flags, so a wheel runs on every CPU
            extra_compile_args=["-O3", "-ffp-contract=off"],
            optional=True,
        )
    ]
)
