"""The resource report and the storage of the built objects agree with the memory pass: per node,
static memory is the memory pass's cells x 8 bytes (plus one 16-bit head per ring buffer), and the
link buffers hold exactly the links' delay elements."""

import json
import subprocess

import numpy as np
import pytest

from mesocircuit.analysis.memory import memory
from mesocircuit.ccode import codegen
from mesocircuit.ccode.build import make, run_impulse
from mesocircuit.graph import BlockKind, simulate_batch

from codegen_cases import CASES


def _symbols(obj):
    """{name: (type, size)} of the symbols an object file defines (binutils nm)."""
    out = subprocess.run(["nm", "-S", "--defined-only", str(obj)], capture_output=True, text=True, check=True).stdout
    table = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4:
            table[parts[3]] = (parts[2], int(parts[1], 16))
    return table


def _static_data(obj):
    return {k: size for k, (kind, size) in _symbols(obj).items() if kind in "bBdD"}


@pytest.mark.parametrize("case", CASES)
def test_static_memory_per_node_is_the_memory_pass_cells_plus_line_heads(built, case):
    b = built[(case, "per-node")]
    mem = memory(b.graph)
    rep = b.code.resources
    for i in range(b.code.programs.n_nodes):
        data = _static_data(b.folder / f"node_{i}.o")
        cells = int(mem.cells_per_node[i])
        assert data.get(f"node_{i}_cells", 0) == 8 * cells
        assert sum(data.values()) == 8 * cells + int(rep.head_bytes[i])          # nothing else is static
        assert set(data) <= {f"node_{i}_cells", f"node_{i}_head"}
        assert rep.cell_bytes[i] == 8 * cells and rep.delay_cells[i] == cells
        reads = mem.link_reader == i
        assert rep.link_buffer_cells[i] == int(mem.link_latency[reads].sum())
        assert rep.state_bytes[i] == sum(data.values()) + 8 * int(mem.link_latency[reads].sum())


@pytest.mark.parametrize("case", CASES)
def test_link_buffers_hold_exactly_the_links_delay_elements(built, case):
    for variant in ("per-node", "table"):
        b = built[(case, variant)]
        link_elements = memory(b.graph).link_elements
        size = _static_data(b.folder / "closed_loop.o").get("mc_link_buf")
        assert size == 8 * max(link_elements, 1)            # C99 has no empty arrays: one unused cell if none
        assert int(b.code.resources.link_buffer_bytes.sum()) == 8 * link_elements


def test_table_variant_storage_is_the_memory_pass_total(built):
    b = built[("paper_sls", "table")]
    data = _static_data(b.folder / "node_generic.o")
    assert data["mc_cells"] == 8 * memory(b.graph).cells_total
    assert data["mc_head"] == 2 * b.code.programs.line_len.size


@pytest.mark.parametrize("case", ["paper_sls", "multistate"])
def test_nodes_call_nothing_and_share_nothing(built, case):
    """Each node's object needs no symbol from outside (no heap, no libc, no other node) and defines
    only its own functions and storage."""
    b = built[(case, "per-node")]
    for i in range(b.code.programs.n_nodes):
        obj = b.folder / f"node_{i}.o"
        undefined = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True, check=True).stdout
        assert undefined.strip() == ""
        names = {k for k, (kind, _) in _symbols(obj).items() if kind.upper() in "TBD"}
        assert names <= {f"node_{i}_send", f"node_{i}_step", f"node_{i}_cells", f"node_{i}_head"}
        assert "malloc" not in (b.folder / f"node_{i}.c").read_text()


@pytest.mark.parametrize("case", CASES)
def test_multiply_adds_and_messages_are_the_graphs_gains_and_links(built, case):
    b = built[(case, "per-node")]
    g, rep = b.graph, b.code.resources
    N = b.code.programs.n_nodes
    gains = g.kind == BlockKind.GAIN
    nonunit = gains & (np.abs(g.value) != 1.0)
    assert np.array_equal(rep.multiply_adds, np.bincount(g.node[nonunit], minlength=N))
    links = np.flatnonzero(g.kind == BlockKind.LINK)
    assert np.array_equal(rep.messages_received, np.bincount(g.node[links], minlength=N))
    into = np.isin(g.dst, links)
    sender = g.node[g.src[into]]
    assert np.array_equal(rep.messages_sent, np.bincount(sender, minlength=N))
    assert rep.messages_sent.sum() == rep.messages_received.sum() == links.size


def test_resources_json_is_the_report_and_adds_up(built):
    b = built[("paper_sls", "table")]
    data = json.loads((b.folder / "resources.json").read_text())
    assert data["variant"] == "table" and data["real_bytes"] == 8
    nodes = data["nodes"]
    assert [d["delay_cells"] for d in nodes] == memory(b.graph).cells_per_node.tolist()
    for key, total in data["totals"].items():
        assert total == sum(d[key] for d in nodes)
    assert all(d["state_bytes"] == d["cell_bytes"] + d["link_buffer_bytes"] + d["head_bytes"] for d in nodes)
    assert data["totals"]["table_bytes"] > 0


def test_float32_error_is_what_running_its_harness_measures(built, tmp_path):
    """--float32 reports the error of single precision; rebuilding the written code and running its
    harness on the same impulses gives exactly that number."""
    b = built[("paper_sls", "per-node")]
    code = codegen(b.compiled, tmp_path / "f32", variant="table", float32=True)
    f = code.resources.float32
    assert code.resources.real == "float" and code.resources.real_bytes == 4
    assert "typedef float mc_real;" in (tmp_path / "f32" / "mesocircuit_nodes.h").read_text()
    make(tmp_path / "f32")
    steps, n = f["steps"], b.n
    w = np.zeros((n, steps, n))
    w[np.arange(n), 0, np.arange(n)] = 1.0
    tr = simulate_batch(b.graph, w)
    want = np.concatenate([tr.x, tr.x_final[:, None, :]], axis=1)
    err = max(float(np.abs(run_impulse(tmp_path / "f32", j, steps, n) - want[j]).max()) for j in range(n))
    assert f["max_error"] == err
    assert 0 < f["relative_error"] < 1e-5            # single precision: ~1e-7 of the peak, not 1e-16
    assert json.loads((tmp_path / "f32" / "resources.json").read_text())["float32"]["max_error"] == err
    assert np.all(code.resources.cell_bytes == 4 * code.resources.delay_cells)
