"""C backend: per-node C99 controllers generated from the compiled graph IR, a closed-loop harness
(network + plant), a Makefile and a per-node resource report. Layering: reads graph/ (the IR and its
schedule) and analysis/memory (to check its storage); never reads the closed-loop maps R, M."""

import sys as _sys
import types as _types

from mesocircuit.codegen.api import VARIANTS, GeneratedCode, choose_variant, codegen, generate
from mesocircuit.codegen.program import CodegenError, NodePrograms, build_programs
from mesocircuit.codegen.resources import ResourceReport, format_resources, resource_report

__all__ = ["codegen", "generate", "GeneratedCode", "choose_variant", "VARIANTS", "CodegenError", "NodePrograms",
           "build_programs", "ResourceReport", "format_resources", "resource_report"]


class _CallableModule(_types.ModuleType):
    """Importing this subpackage rebinds `mesocircuit.codegen` from the package-level function to this
    module; calling the module keeps `mc.codegen(compiled, out_dir)` working either way, with the
    function's signature, and `help(mc.codegen)` reads the function's docstring (set below)."""

    def __call__(self, compiled, out_dir, variant: str = "auto", float32: bool = False, horizon: int | None = None):
        return codegen(compiled, out_dir, variant=variant, float32=float32, horizon=horizon)


_sys.modules[__name__].__class__ = _CallableModule
# what mc.codegen documents is the function it calls (the package is described in its opening comment)
__doc__ = codegen.__doc__
