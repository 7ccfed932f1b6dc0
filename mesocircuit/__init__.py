"""mesocircuit: SLS controllers for networked linear plants, compiled to signal-flow graphs.

Layers (data flows one way): synthesis -> compiler -> graph -> analysis; cli.py on top.
"""

__version__ = "0.1.0"


def codegen(compiled, out_dir, **options):
    """Write per-node C99 controllers, the closed-loop harness and a Makefile for a compiled controller
    into out_dir (see mesocircuit.codegen.codegen for the options); imported on first use."""
    from mesocircuit.codegen import codegen as _codegen

    return _codegen(compiled, out_dir, **options)
