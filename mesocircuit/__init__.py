"""mesocircuit: SLS controllers for networked linear plants, compiled to signal-flow graphs.

Layers (data flows one way): synthesis -> compiler -> graph -> analysis; cli.py on top.
"""

__version__ = "0.1.0"

# mc.ablate / mc.sweep / mc.tolerance_price (mesocircuit/experiments), loaded on first use so that
# `import mesocircuit` stays light
_EXPERIMENTS = ("ablate", "ablate_blocks", "sweep", "tolerance_price")


def __getattr__(name):
    if name in _EXPERIMENTS:
        import mesocircuit.experiments as _experiments

        return getattr(_experiments, name)
    raise AttributeError(f"module 'mesocircuit' has no attribute {name!r}")
