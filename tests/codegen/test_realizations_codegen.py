"""The C backend on every SLS realization of the paper's ring (DESIGN.md section 8): the generated
per-node controllers, built with cc and run in the closed-loop harness, reproduce R(k) e_j for an
impulse at every state j, k = 0..T (what the realization check holds the graph to), for each way of
building the same design; broadcast's history links (latency 0, sending a cell) are generated one step
earlier from the cell before it, so its step keeps one round of messages."""

import subprocess

import numpy as np
import pytest

from mesocircuit.ccode import codegen
from mesocircuit.ccode.build import parse_states
from mesocircuit.realizations.compile import compile_maps

REALIZATIONS = ("patch", "wires", "broadcast", "plant-model")


@pytest.fixture(scope="module")
def built(cc, paper_maps, tmp_path_factory):
    root = tmp_path_factory.mktemp("realizations")
    out = {}
    for name in REALIZATIONS:
        compiled = compile_maps(paper_maps, realization=name)
        folder = root / name
        codegen(compiled, folder, variant="per-node")
        out[name] = (compiled, folder, subprocess.Popen(["make", "-C", str(folder)], stdout=subprocess.PIPE,
                                                        stderr=subprocess.PIPE, text=True))
    done = {}
    for name, (compiled, folder, proc) in out.items():
        stdout, stderr = proc.communicate()
        assert proc.returncode == 0, stderr
        done[name] = (compiled, folder)
    return done


@pytest.mark.parametrize("realization", REALIZATIONS)
def test_the_harness_reproduces_R_for_every_impulse(built, paper_maps, realization):
    compiled, folder = built[realization]
    T, n = paper_maps.horizon, paper_maps.n_states
    R = paper_maps.dense_R()                     # (T + 1, n, n)
    scale = np.abs(R).max()
    for j in range(n):
        proc = subprocess.run([str(folder / "closed_loop"), str(j), str(T)], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        x = parse_states(proc.stdout, n)         # x(0) .. x(T)
        assert x.shape == (T + 1, n)
        # the realization error the compiler priced, plus round-off of T steps
        err = np.abs(x - R[:, :, j]).max()
        assert err <= compiled.realization_error + 1e-12 * scale, (realization, j, err)


def test_broadcasts_history_links_are_generated_one_step_earlier_and_counted(built):
    # broadcast sends delta-hat_j(t - d) from j's history over latency-0 links, and a node's fresh delta-hat
    # (which depends on such a message) over another: generated as one message round per step, each
    # history link as a latency-1 link sending the cell before it; the storage report says so
    from mesocircuit.analysis.memory import memory
    from mesocircuit.ccode.program import build_programs

    compiled, _ = built["broadcast"]
    prog = build_programs(compiled.graph)
    assert prog.in_retimed is not None and prog.in_retimed.any()
    mem = memory(compiled.graph)
    assert int(prog.in_latency.sum()) == mem.link_elements + int(prog.in_retimed.sum())
    assert built["patch"][0] is not None and build_programs(built["patch"][0].graph).in_retimed is None
