"""Issue 29 section 2: a measurement with more sensors than states (redundant rows of C, p > n) is a legitimate
output-feedback plant. The graph numbers its sensors 0..p-1 in the y summers, C gains, N and L gains, y lines
and links and the sensing elements; validation checks those fields against the sensors, not the states (it
refused "block ... has source state 9, outside -1..7"). The compiled graph passes its own validation, executes
to the four maps, survives a JSON round trip and reads back its C."""

from __future__ import annotations

import numpy as np
import pytest

from mesocircuit.analysis.outfb import check_outfb_realization
from mesocircuit.graph.export_json import graph_from_json, graph_to_json
from mesocircuit.graph.ir import Role
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.realizations.output_feedback import measurement_of_graph
from mesocircuit.synthesis import SynthesisProblem, ring
from mesocircuit.synthesis.outfb import synthesize_output_feedback
from mesocircuit.io.plant_matrices import measurement_from_matrices


@pytest.mark.parametrize("sense_delay", [0, 1])
def test_more_sensors_than_states_compiles_validates_and_reproduces_the_maps(sense_delay):
    plant = ring()
    C = np.vstack([np.eye(8), np.eye(8)[:4], 2 * np.eye(8)[4:]])   # 16 sensors on 8 states
    meas = measurement_from_matrices(plant, C, sigma_v=0.1)
    problem = SynthesisProblem(horizon=10, locality=3, comm_speed=2, act_delay=0, fir=False, state_weight=1.0,
                               input_weight=1e-6, sense_delay=sense_delay)
    maps = synthesize_output_feedback(plant, problem, meas)
    compiled = compile_maps(maps, tol=0.0)   # builds, so the graph passed its validation
    graph = compiled.graph
    assert int((graph.role == Role.Y).sum()) == 16 and int(graph.source.max()) >= 8   # sensor 8.. is used
    scale = max(abs(np.hstack([x.toarray().ravel() for f in "RNML" for x in getattr(maps, f)])).max(), 1.0)
    assert check_outfb_realization(graph, maps).max_error < 1e-9 * scale
    back = graph_from_json(graph_to_json(graph))   # the same one check on reading
    C_back, node = measurement_of_graph(back)
    assert (abs(C_back - meas.C) > 0).nnz == 0 and node.tolist() == meas.sensor_node.tolist()
