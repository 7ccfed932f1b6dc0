"""Compiler: ClosedLoopMaps -> graph IR (lowering only)."""

from mesocircuit.compiler.lower import DEFAULT_TOL, CompiledController, closed_loop_response, compile_maps

__all__ = ["compile_maps", "CompiledController", "DEFAULT_TOL", "closed_loop_response"]
from mesocircuit.compiler.size import SizeEstimate, check_size, estimate_size  # noqa: E402

__all__ += ["SizeEstimate", "check_size", "estimate_size"]
