"""The C backend and the IOP circuit (realizations/iop.py): not generated yet. Its "codegen.generate" hook
refuses with the reason and what to use instead."""

from __future__ import annotations

from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Realization
from mesocircuit.realizations.base import register_hook

__all__ = ["refuse_iop"]


def refuse_iop(compiled, *args, **kwargs):
    """InputError: the generated code sends every link's signal before the step's messages arrive, and an IOP
    action u_p(t) depends on this step's measurements from other nodes."""
    raise InputError("the C code generator does not build IOP circuits yet: it sends every link's signal before the "
                     "step's messages arrive, and an IOP action u_p(t) depends on this step's measurements from other "
                     "nodes; export the circuit with --graph-json, or generate the SLS output-feedback circuit "
                     "(parametrization \"sls\")")


register_hook(Realization.IOP, "codegen.generate", refuse_iop)
