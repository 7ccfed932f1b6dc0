"""The C backend on the IOP controller (realizations/iop.py, u = Z^-1 Y y): the generated per-node code, built with
cc and run in the closed-loop harness, follows the graph executor on an impulse at every state, in both variants.
Its step keeps the backend's two phases: the send phase forms every node's measurements y_q(t) (from the sensors)
and sends them and the actions its u cells hold from the step before, u_p'(t-1); the step phase, with every
message in, forms u_p(t) from this step's y of other nodes."""

import subprocess

import numpy as np
import pytest

import mesocircuit as mc
from mesocircuit.ccode import codegen
from mesocircuit.ccode.build import parse_states
from mesocircuit.ccode.program import CELL, SUM, build_programs
from mesocircuit.graph.execute import simulate
from mesocircuit.graph.ir import Role
from mesocircuit.realizations.compile import compile_maps
from mesocircuit.synthesis.outfb import measurement
from mesocircuit.synthesis.outfb.iop import synthesize_iop

VARIANTS = ("per-node", "table")


@pytest.fixture(scope="module")
def iop(cc, tmp_path_factory):
    plant = mc.chain(6, spectral_radius=0.5)
    maps = synthesize_iop(plant, mc.SynthesisProblem(horizon=8, input_weight=1.0),
                          measurement(plant, "even", sigma_v=0.1), taps=4)
    compiled = compile_maps(maps)
    root = tmp_path_factory.mktemp("iop")
    procs = {}
    for variant in VARIANTS:
        codegen(compiled, root / variant, variant=variant)
        procs[variant] = subprocess.Popen(["make", "-C", str(root / variant)], stdout=subprocess.PIPE,
                                          stderr=subprocess.PIPE, text=True)
    for proc in procs.values():
        _, stderr = proc.communicate()
        assert proc.returncode == 0, stderr
    return compiled, root


@pytest.mark.parametrize("variant", VARIANTS)
def test_the_harness_follows_the_graph_executor_for_every_impulse(iop, variant):
    compiled, root = iop
    graph = compiled.graph
    A = graph.plant.A.toarray()
    n, steps = graph.n_states, 3 * int(graph.provenance.horizon)   # past the horizon: the loop keeps running
    for j in range(n):
        proc = subprocess.run([str(root / variant / "closed_loop"), str(j), str(steps)], capture_output=True,
                              text=True)
        assert proc.returncode == 0, proc.stderr
        x = parse_states(proc.stdout, n)
        w = np.zeros((steps + 1, n))
        w[0, j] = 1.0
        want = simulate(graph, w).x
        assert x.shape == want.shape
        scale = np.abs(want).max()
        assert np.abs(x - want).max() <= 1e-12 * scale, (variant, j)
        # the controller acts: the closed loop is not the plant's own response A^(t-1) e_j
        free = np.array([np.linalg.matrix_power(A, t - 1)[:, j] if t else np.zeros(n) for t in range(steps + 1)])
        assert np.abs(want - free).max() > 1e-3 * scale


def test_its_step_sends_y_and_the_held_actions_in_the_send_phase(iop):
    compiled, _ = iop
    graph = compiled.graph
    prog = build_programs(graph)
    # every link of the IOP keeps latency 0: a y link sends the measurement summer, a u link the cell u_p'(t-1)
    assert np.all(prog.in_latency == 0) and prog.in_retimed is None
    role = graph.role[prog.in_link]
    sent = prog.out.kind[prog.in_from]
    assert set(sent[role == Role.Y_LINK]) == {SUM} and set(sent[role == Role.LINK]) == {CELL}
    assert np.count_nonzero(role == Role.LINK) > 0 and np.count_nonzero(role == Role.Y_LINK) > 0
    # the measurement summers are formed in the send phase, the action summers u_p after the messages arrive
    early = np.concatenate([prog.sum_block[prog.sum_off[i]:prog.sum_off[i] + prog.n_send[i]]
                            for i in range(prog.n_nodes)])
    assert set(graph.role[early]) == {Role.Y}
