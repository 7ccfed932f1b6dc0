"""mesocircuit: SLS controllers for networked linear plants, compiled to signal-flow graphs.

Layers (data flows one way): synthesis -> compiler -> graph -> analysis; cli.py on top.
"""

__version__ = "0.1.0"

# user-facing helpers for bringing one's own plant, imported on first use (python-control is optional)
_LAZY = {
    "from_statespace": "mesocircuit.interop", "to_statespace": "mesocircuit.interop",
    "load_plant_file": "mesocircuit.synthesis.plant_files", "plant_from_matrices": "mesocircuit.synthesis.plant_files",
    "save_plant_npz": "mesocircuit.synthesis.plant_files", "load_edge_graph": "mesocircuit.synthesis.plant_files",
    "swing_plant": "mesocircuit.synthesis.swing",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mesocircuit' has no attribute {name!r}")
