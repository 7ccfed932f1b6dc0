"""Compiler: ClosedLoopMaps -> graph IR (lowering only)."""

from mesocircuit.compiler.lower import DEFAULT_TOL, CompiledController, check_tol, compile_maps

__all__ = ["compile_maps", "CompiledController", "DEFAULT_TOL", "check_tol"]
from mesocircuit.compiler.size import SizeEstimate, check_size, estimate_size  # noqa: E402

__all__ += ["SizeEstimate", "check_size", "estimate_size"]
