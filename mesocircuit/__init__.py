"""mesocircuit: SLS controllers for networked linear plants, compiled to signal-flow graphs.

    import mesocircuit as mc
    result = mc.run(mc.load_spec(mc.example_path("paper_ring.toml")))   # what `compile` prints

Layers (data flows one way): synthesis -> compiler -> graph -> analysis; cli.py on top. The names
below are the user-facing API; each is imported from its layer on first use (module __getattr__),
so `import mesocircuit` and `mesocircuit --help` stay cheap. To export another name, add one line
to _EXPORTS: "name": "module" (or "module:attribute" when the names differ).
"""

from __future__ import annotations

import importlib

from mesocircuit.core.presenters import register_presenter

__version__ = "0.1.0"

_EXPORTS = {
    # plants
    "Plant": "mesocircuit.synthesis",
    "ring": "mesocircuit.synthesis",
    "chain": "mesocircuit.synthesis",
    "grid": "mesocircuit.synthesis",
    "from_graph": "mesocircuit.synthesis",
    # synthesis
    "SynthesisProblem": "mesocircuit.synthesis",
    "RunSettings": "mesocircuit.synthesis",
    "synthesize": "mesocircuit.synthesis",
    "ClosedLoopMaps": "mesocircuit.synthesis",
    # controller refinement (two-step SLS): another controller for the same closed loop
    "RefineProblem": "mesocircuit.synthesis.refine",
    "refine_controller": "mesocircuit.synthesis.refine",
    "refine_sweep": "mesocircuit.experiments",
    # compiler
    "compile_maps": "mesocircuit.realizations.compile",
    "CompiledController": "mesocircuit.realizations.compile",
    # analysis
    "analyze": "mesocircuit.analysis",
    "AnalysisReport": "mesocircuit.analysis",
    "numerical_health": "mesocircuit.analysis",
    "controller_equations": "mesocircuit.analysis",
    # graph: execution and drawings
    "simulate": "mesocircuit.graph",
    "to_dot": "mesocircuit.graph.export_dot",
    "render_svg": "mesocircuit.graph.export_dot",
    "to_html": "mesocircuit.viewer",
    # C backend: mc.codegen(compiled, out_dir), the function of the subpackage mesocircuit.ccode
    "codegen": "mesocircuit.ccode.api",
    # specs, examples and the whole job
    "load_spec": "mesocircuit.spec",
    "spec_from_options": "mesocircuit.spec",
    "example_path": "mesocircuit.examples",
    "compile_spec": "mesocircuit.spec.controller",   # spec -> synthesize -> compile, as every command does it
    "run": "mesocircuit.pipeline",
    "Result": "mesocircuit.pipeline",
    # experiments: ablation, sweeps, the tolerance-price curve
    "ablate": "mesocircuit.experiments",
    "compare": "mesocircuit.experiments.compare",
    "ablate_blocks": "mesocircuit.experiments",
    "sweep": "mesocircuit.experiments",
    "tolerance_price": "mesocircuit.experiments",
    # time responses of a compiled controller with its plant (what `mesocircuit simulate` writes)
    "time_response": "mesocircuit.experiments.time_response",
    "TimeResponse": "mesocircuit.experiments.time_response",
    # bring your own plant (python-control is an optional extra)
    "load_plant_file": "mesocircuit.io.plant_files",
    "plant_from_matrices": "mesocircuit.io.plant_matrices",
    "save_plant_npz": "mesocircuit.io.plant_files",
    "load_edge_graph": "mesocircuit.io.graph_files",
    "swing_plant": "mesocircuit.synthesis.swing",
    "from_statespace": "mesocircuit.interop",
    "to_statespace": "mesocircuit.interop",
    # errors
    "MesocircuitError": "mesocircuit.core.errors",
    "InputError": "mesocircuit.core.errors",
}

__all__ = sorted(_EXPORTS)


def _compiled_controller_html(compiled) -> str:
    """A compiled controller's notebook view: the interactive viewer (imported on first display), or its plain
    table, with the viewer's reason, for a circuit the viewer does not draw."""
    from mesocircuit.core.errors import InputError
    from mesocircuit.viewer.display import compiled_html

    try:
        return compiled_html(compiled)
    except InputError as exc:
        import html

        from mesocircuit.realizations.display import compiled_table

        return compiled_table(compiled) + f"<p>{html.escape(str(exc))}</p>"


# displays that need a layer above their class (core/presenters.py); this package is imported before any
# of its submodules, so they are registered before any object can be shown
register_presenter("CompiledController._repr_html_", _compiled_controller_html)


def __getattr__(name: str):
    target = _EXPORTS.get(name)
    if target is None:
        raise AttributeError(f"module 'mesocircuit' has no attribute {name!r}; the API is {', '.join(__all__)}")
    module, _, attribute = target.partition(":")
    value = getattr(importlib.import_module(module), attribute or name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
