"""Foreign test FMUs written in C (FMI 2 and FMI 3), compiled on demand; see README.md."""

from .build import MODELS, build_test_fmu

__all__ = ["MODELS", "build_test_fmu"]
