"""C backend: per-node C99 controllers generated from the compiled graph IR, a closed-loop harness
(network + plant), a Makefile and a per-node resource report; its entry is `codegen` (`mc.codegen(compiled,
out_dir)`). Layering: reads graph/ (the IR and its
schedule) and analysis/memory (to check its storage); never reads the closed-loop maps R, M."""

from mesocircuit.ccode.api import VARIANTS, GeneratedCode, choose_variant, codegen, generate
from mesocircuit.ccode.program import CodegenError, NodePrograms, build_programs
from mesocircuit.ccode.resources import ResourceReport, format_resources, resource_report
from mesocircuit.ccode import outfb  # noqa: F401 - register its circuit's codegen hooks (the IOP needs none)

__all__ = ["codegen", "generate", "GeneratedCode", "choose_variant", "VARIANTS", "CodegenError", "NodePrograms",
           "build_programs", "ResourceReport", "format_resources", "resource_report"]

