"""mesocircuit: SLS controllers for networked linear plants, compiled to signal-flow graphs.

Layers (data flows one way): synthesis -> compiler -> graph -> analysis; cli.py on top.
"""

__version__ = "0.1.0"
