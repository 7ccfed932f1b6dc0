"""The viewer and the IOP circuit (realizations/iop.py): not drawn yet. Its "viewer.circuit" hook refuses with
what to use instead, before the generic page builder would read the circuit as state feedback."""

from __future__ import annotations

from mesocircuit.core.errors import InputError
from mesocircuit.core.methods import Realization
from mesocircuit.realizations.base import register_hook
from mesocircuit.viewer.data import PageCircuit

__all__ = ["IOPNotDrawn"]


class IOPNotDrawn(PageCircuit):
    """The IOP's page circuit: every page of an IOP graph is refused (InputError naming the exports to use)."""

    realization = Realization.IOP

    def passes(self, graph, classification, mem):
        raise InputError("the interactive viewer does not draw IOP circuits yet; export the circuit with --dot "
                         "(drawing) or --graph-json (the kept gains), or view the SLS output-feedback circuit "
                         "(parametrization \"sls\")")


register_hook(Realization.IOP, "viewer.circuit", IOPNotDrawn())
