"""The controllers the C backend tests generate code for (solved in the session fixture)."""

import networkx as nx
import numpy as np

from mesocircuit.synthesis import Plant, SynthesisProblem, ring, synthesize

PAPER = dict(locality=2, comm_speed=1, horizon=20)


def swing_plant(n_nodes: int = 6) -> Plant:
    """A ring of buses with two states each (angle, frequency), actuated in frequency at every bus;
    slightly unstable, neighbours coupled through the angle differences."""
    topo = nx.cycle_graph(n_nodes)
    n = 2 * n_nodes
    A = np.zeros((n, n))
    for v in range(n_nodes):
        th, om = 2 * v, 2 * v + 1
        A[th, th], A[th, om], A[om, th], A[om, om] = 1.0, 0.1, -0.2, 0.95
        for u in topo.neighbors(v):
            A[om, 2 * u] += 0.05
            A[om, th] -= 0.05
    B = np.zeros((n, n_nodes))
    B[2 * np.arange(n_nodes) + 1, np.arange(n_nodes)] = 1.0
    return Plant(A=1.05 * A, B=B, state_node=np.repeat(np.arange(n_nodes), 2), actuator_node=np.arange(n_nodes),
                 topology=topo, name="swing6")


def _cases():
    return {
        "paper_sls": lambda: synthesize(ring(), SynthesisProblem(method="sls", **PAPER)),
        "fir_ring": lambda: synthesize(ring(actuated="all"), SynthesisProblem(method="sls", locality=2, comm_speed=1,
                                                                            horizon=10, fir=True, input_weight=1.0)),
        "mdesign": lambda: synthesize(ring(), SynthesisProblem(method="mdesign", **PAPER)),
        # M-Design never feeds the state back, so on the unstable paper ring the plant's own modes
        # amplify round-off by 1.8^t; 200-step runs use the same design on a stable ring
        "mdesign_stable": lambda: synthesize(ring(spectral_radius=0.9), SynthesisProblem(method="mdesign", **PAPER)),
        "multistate": lambda: synthesize(swing_plant(), SynthesisProblem(method="sls", locality=2, comm_speed=1,
                                                                         horizon=12, fir=True)),
        "lqr": lambda: synthesize(ring(), SynthesisProblem(method="lqr", horizon=20)),
    }


CASES = tuple(_cases())
VARIANTS = ("per-node", "table")
