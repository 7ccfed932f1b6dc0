"""Hostile and damaged files a user may be handed (issue 21, sections 2 and 3): decompression bombs,
zip members that are corrupt, encrypted or compressed with an unknown method, .npy headers that lie,
.mat variables whose shapes or compressed streams are huge, specs and graph JSON nested too deeply,
devices and pipes given as files, files larger than their cap. Each is refused with exit 2 (or
InputError from the API) and one line naming the file and the array, key or field, quickly and
before anything large is allocated; file names and file content appear in messages only escaped,
and content only as a short excerpt. Good files still load as they did."""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

import mesocircuit.graph.export_json as export_json
import mesocircuit.spec.parse as spec_parse
import mesocircuit.io.graph_files as graph_files
import mesocircuit.io.plant_file_limits as plant_file_limits
from mesocircuit.cli import main
from mesocircuit.core.display import EXCERPT_CHARS, display_path, excerpt
from mesocircuit.core.errors import InputError
from mesocircuit.spec import load_spec
from mesocircuit.io.graph_files import load_edge_graph
from mesocircuit.io.plant_files import load_plant_file

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "mesocircuit" / "examples"
A3 = np.eye(3) * 0.5
B3 = np.eye(3)


@contextlib.contextmanager
def _fails_if_it_blocks(seconds: int = 60):
    """A call that would block for ever (an open() waiting for a FIFO's writer) fails the test instead
    of hanging the suite; not a timing assertion (the refusal itself takes milliseconds)."""
    def blocked(signum, frame):
        raise AssertionError(f"the call blocked for {seconds} s instead of refusing the input")

    previous = signal.signal(signal.SIGALRM, blocked)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


# ------------------------------------------------------------------ building hostile files by hand

def npy_bytes(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def raw_npy_header(text: str) -> bytes:
    """A version 1.0 .npy header holding `text` (padded as numpy pads it)."""
    raw = text.encode() + b" " * (63 - (10 + len(text.encode())) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(raw)) + raw


def npy_header(descr: str, shape: tuple, fortran: bool = False) -> bytes:
    """A version 1.0 .npy header declaring `descr` and `shape` (no data follows)."""
    return raw_npy_header(repr({"descr": descr, "fortran_order": fortran, "shape": shape}))


def write_npz(path: Path, members: dict, method=zipfile.ZIP_DEFLATED) -> Path:
    with zipfile.ZipFile(path, "w", method) as zf:
        for key, value in members.items():
            zf.writestr(key + ".npy", value if isinstance(value, bytes) else npy_bytes(value))
    return path


def patch_zip_headers(path: Path, local_offset: int, central_offset: int, fmt: str, value) -> None:
    """Set one field in every local and central zip header (e.g. the flags or the method)."""
    raw = bytearray(path.read_bytes())
    for signature, offset in ((b"PK\x03\x04", local_offset), (b"PK\x01\x02", central_offset)):
        at = raw.find(signature)
        while at >= 0:
            if fmt == "flag":
                raw[at + offset] |= value
            else:
                raw[at + offset:at + offset + struct.calcsize(fmt)] = struct.pack(fmt, value)
            at = raw.find(signature, at + 4)
    path.write_bytes(bytes(raw))


def corrupt_deflate(tmp_path):
    """A's deflate stream damaged so that inflating it fails (not merely a wrong CRC): the first
    damage, past the .npy header, that zlib itself rejects."""
    import zlib

    path = write_npz(tmp_path / "corrupt.npz", {"A": np.eye(200) * 0.5 + 0.01, "B": np.ones((200, 1))})
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("A.npy")
    raw = bytearray(path.read_bytes())
    name_len, extra_len = struct.unpack("<HH", raw[info.header_offset + 26:info.header_offset + 30])
    start = info.header_offset + 30 + name_len + extra_len
    stream = bytes(raw[start:start + info.compress_size])
    for at in range(64, len(stream) - 16, 8):
        damaged = stream[:at] + b"\xff" * 16 + stream[at + 16:]
        try:
            zlib.decompressobj(-15).decompress(damaged)
        except zlib.error:
            raw[start:start + len(stream)] = damaged
            path.write_bytes(bytes(raw))
            return path
    raise AssertionError("no damage found that zlib rejects")


def encrypted(tmp_path):
    path = write_npz(tmp_path / "encrypted.npz", {"A": A3, "B": B3}, zipfile.ZIP_STORED)
    patch_zip_headers(path, 6, 8, "flag", 0x1)
    return path


def method_99(tmp_path):
    path = write_npz(tmp_path / "method99.npz", {"A": A3, "B": B3}, zipfile.ZIP_STORED)
    patch_zip_headers(path, 8, 10, "<H", 99)
    return path


NPZ_CASES = {
    # case: (builder, words the one line must contain)
    "string dt": (lambda p: write_npz(p / "s.npz", {"A": A3, "B": B3, "dt": np.array("0.1")}), ["'dt'", "<U3"]),
    "complex dt": (lambda p: write_npz(p / "c.npz", {"A": A3, "B": B3, "dt": np.array(0.1 + 1j)}),
                   ["'dt'", "complex"]),
    "corrupt deflate": (corrupt_deflate, ["'A'", "damaged"]),
    "encrypted member": (encrypted, ["'A'", "encrypted"]),
    "garbage npy header": (lambda p: write_npz(p / "g.npz", {"A": raw_npy_header("{'descr': (((((((((("), "B": B3}),
                           ["'A'", "not a readable .npy member"]),
    "negative shape": (lambda p: write_npz(p / "n.npz", {"A": npy_header("<f8", (-3, 3)), "B": B3}),
                       ["'A'", "(-3, 3)", "negative"]),
    "compression method 99": (method_99, ["'A'", "compression method 99"]),
    "header lies (more)": (lambda p: write_npz(p / "l.npz", {"A": npy_header("<f8", (999, 99)) + A3.tobytes(),
                                                             "B": B3}),
                           ["'A'", "(999, 99)", "791,208 bytes", "holds 72 bytes", "does not match"]),
    "header lies (less)": (lambda p: write_npz(p / "m.npz", {"A": npy_header("<f8", (2, 2)) + A3.tobytes(), "B": B3}),
                           ["'A'", "(2, 2)", "32 bytes", "holds 72 bytes"]),
    "void dtype bomb": (lambda p: write_npz(p / "v.npz", {"A": A3, "B": B3,
                                                          "dt": npy_header("|V2000000000", ()) + bytes(8)}),
                        ["'dt'", "|V2000000000"]),
    "unicode label bomb": (lambda p: write_npz(p / "u.npz", {"A": A3, "B": B3,
                                                             "node_labels": npy_header("<U67108864", (3,))}),
                           ["'node_labels'", "67,108,864 characters"]),
    "declared bytes bomb": (lambda p: write_npz(p / "b.npz", {"A": npy_header("<f8", (16000, 16000)), "B": B3}),
                            ["'A'", "2,048,000,000 bytes", "refused before reading"]),
    "no B": (lambda p: write_npz(p / "nob.npz", {"A": A3, "junk\x1b[2J": A3}), ["no array named 'B'", "\\x1b"]),
    "one save_npz matrix": (lambda p: write_npz(p / "one.npz", {"format": np.array("csr"), "shape": np.array([3, 3]),
                                                               "data": np.ones(3)}), ["single sparse matrix"]),
}


@pytest.mark.parametrize("case", sorted(NPZ_CASES))
def test_hostile_npz_is_refused_in_one_line_naming_the_array(tmp_path, case):
    build, words = NPZ_CASES[case]
    path = build(tmp_path)
    with pytest.raises(InputError) as info:
        load_plant_file(path)
    message = str(info.value)
    assert "\n" not in message and "\x1b" not in message
    assert str(path) in message and "pickle" not in message
    for word in words:
        assert word in message, f"{case}: {word!r} missing from: {message}"


def test_unknown_members_stay_unread(tmp_path):
    """An unknown member that could not even be inflated (method 99, a 2 GB header) does not stop
    the plant from loading: it is never opened."""
    good = write_npz(tmp_path / "good.npz", {"A": A3, "B": B3})
    path = tmp_path / "extra.npz"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info))
        dst.writestr("junk.npy", npy_header("|V2000000000", ()) + bytes(16))
        dst.writestr("more.npy", b"\x00" * 4096)
    raw = bytearray(path.read_bytes())
    for signature, offset in ((b"PK\x03\x04", 8), (b"PK\x01\x02", 10)):   # method 99 for the last member only
        at = raw.rfind(signature)
        raw[at + offset:at + offset + 2] = struct.pack("<H", 99)
    path.write_bytes(bytes(raw))
    plant = load_plant_file(path)
    reference = load_plant_file(good)
    assert (plant.A != reference.A).nnz == 0 and (plant.B != reference.B).nnz == 0


def _mat_variable(name: str, arr, compress: bool) -> bytes:
    """One top-level .mat v5 variable element, as savemat writes it (compressed or not)."""
    buf = io.BytesIO()
    scipy.io.savemat(buf, {name: arr}, do_compression=compress)
    return buf.getvalue()[128:]


def _mat_file(tmp_path: Path, name: str, variables: list[bytes]) -> Path:
    head = io.BytesIO()
    scipy.io.savemat(head, {"x": np.zeros(1)})
    path = tmp_path / name
    path.write_bytes(head.getvalue()[:128] + b"".join(variables))
    return path


def _huge_dims_variable(compress: bool) -> bytes:
    """A double 'A' whose header declares 16000 x 16000 (2 GB) but holds 4 numbers."""
    element = _mat_variable("A", np.zeros((2, 2)), compress=False)
    dims = struct.pack("<ii", 2, 2)
    at = element.index(dims)
    element = element[:at] + struct.pack("<ii", 16000, 16000) + element[at + 8:]
    if not compress:
        return element
    packed = zlib_compress(element)
    return struct.pack("<II", 15, len(packed)) + packed


def zlib_compress(data: bytes) -> bytes:
    import zlib

    return zlib.compress(data)


@pytest.mark.parametrize("compress", [False, True])
def test_mat_declaring_a_huge_dense_matrix_is_refused_before_reading(tmp_path, compress):
    path = _mat_file(tmp_path, "huge.mat", [_huge_dims_variable(compress), _mat_variable("B", B3, compress)])
    with pytest.raises(InputError) as info:
        load_plant_file(path)
    message = str(info.value)
    assert "\n" not in message and "'A'" in message and "(16000, 16000)" in message
    assert "2,048,000,000 bytes" in message and "refused before reading" in message


def test_mat_compressed_variables_are_counted_as_they_inflate(tmp_path, monkeypatch):
    """whosmat gives a sparse matrix's shape but not its entries: what a compressed variable inflates
    to is counted (nothing kept) against the byte limit before loadmat builds it."""
    rng = np.random.default_rng(1)
    A = sp.random(2000, 2000, density=0.02, random_state=rng, format="csc") * 0.1 + sp.eye(2000) * 0.5
    path = tmp_path / "sparse.mat"
    scipy.io.savemat(path, {"A": A, "B": sp.eye(2000, 1, format="csc")}, do_compression=True)
    assert load_plant_file(path).A.nnz == sp.csr_array(A).nnz            # within the default limit it loads
    monkeypatch.setattr(plant_file_limits, "MAX_PLANT_BYTES", 200_000)         # the stored entries need ~1 MB
    with pytest.raises(InputError) as info:
        load_plant_file(path)
    message = str(info.value)
    assert "inflated" in message and "'A'" in message and "200,000" in message


def test_mat_labels_with_an_empty_cell_and_complex_dt(tmp_path):
    labels = np.empty(3, dtype=object)
    labels[:] = ["a", np.zeros((0, 0)), "c"]
    scipy.io.savemat(tmp_path / "cell.mat", {"A": A3, "B": B3, "node_labels": labels})
    with pytest.raises(InputError, match=r"node_labels\{2\} .*is empty"):
        load_plant_file(tmp_path / "cell.mat")
    scipy.io.savemat(tmp_path / "dt.mat", {"A": A3, "B": B3, "dt": 0.1 + 1j})
    with pytest.raises(InputError, match="dt is complex"):
        load_plant_file(tmp_path / "dt.mat")
    labels[:] = ["a", "bb", "c"]                                          # the good case still reads
    scipy.io.savemat(tmp_path / "ok.mat", {"A": A3, "B": B3, "node_labels": labels})
    assert load_plant_file(tmp_path / "ok.mat").node_labels == ("a", "bb", "c")


# ------------------------------------------------------------------ the CLI on hostile files

def _plant_spec(tmp_path: Path, plant: Path) -> Path:
    spec = tmp_path / "plant.toml"
    spec.write_text(f'[plant]\nkind = "matrices"\nfile = "{plant.name}"\n[synthesis]\nmethod = "lqr"\n')
    return spec


def assert_one_line_exit_2(code, err, *names):
    assert code == 2, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("mesocircuit: error:") and "internal error" not in err, err
    for name in names:
        assert name in err, (name, err)


@pytest.mark.parametrize("case", ["string dt", "corrupt deflate", "encrypted member", "garbage npy header",
                                  "compression method 99", "header lies (more)"])
def test_cli_compile_on_a_damaged_plant_file_exits_2(tmp_path, capsys, case):
    build, words = NPZ_CASES[case]
    spec = _plant_spec(tmp_path, build(tmp_path))
    code = main(["compile", str(spec), "--quiet"])
    assert_one_line_exit_2(code, capsys.readouterr().err, "plant.file", *words)


# The child's own peak: VmHWM of its address space (Linux). ru_maxrss is not that: after a vfork + exec (as
# subprocess starts a child) it carries the parent's peak, so a pytest worker grown past 1 GiB by earlier
# tests made every child here read ~1030 MiB.
_PEAK = ("def _peak():\n"
         "    try:\n"
         "        for line in open('/proc/self/status'):\n"
         "            if line.startswith('VmHWM:'):\n"
         "                return int(line.split()[1]) // 1024\n"
         "    except OSError:\n"
         "        pass\n"
         "    import resource\n"
         "    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024\n")


def _run(*args) -> subprocess.CompletedProcess:
    """The CLI in a fresh interpreter; its peak memory (MiB) is printed as the last stderr line."""
    code = (_PEAK + "import sys\nfrom mesocircuit.cli import main\ncode = main(sys.argv[1:])\n"
            "print('PEAK_MIB', _peak(), file=sys.stderr)\n"
            "sys.exit(code)")
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True, timeout=120)


def _peak_and_message(proc) -> tuple[int, str]:
    *lines, peak = proc.stderr.strip().splitlines()
    assert peak.startswith("PEAK_MIB"), proc.stderr
    return int(peak.split()[1]), "\n".join(lines)


@pytest.mark.parametrize("case", ["declared bytes bomb", "unicode label bomb"])
def test_cli_bomb_plant_files_stay_far_below_a_gigabyte(tmp_path, case):
    """A declared 2 GB matrix and 0.8 GB of label header are refused by a process that stays small."""
    spec = _plant_spec(tmp_path, NPZ_CASES[case][0](tmp_path))
    proc = _run("compile", spec, "--quiet")
    peak, err = _peak_and_message(proc)
    assert_one_line_exit_2(proc.returncode, err, *NPZ_CASES[case][1])
    assert peak < 1024, f"{case}: peak {peak} MiB"


def test_dev_zero_and_a_fifo_as_spec_are_refused_unread(tmp_path):
    proc = _run("compile", "/dev/zero", "--quiet")
    peak, err = _peak_and_message(proc)
    assert_one_line_exit_2(proc.returncode, err, "/dev/zero", "a device", "not a regular file")
    assert peak < 1024
    fifo = tmp_path / "spec.toml"
    os.mkfifo(fifo)
    with _fails_if_it_blocks(), pytest.raises(InputError, match="a pipe"):  # no writer: a blocking open waits
        load_spec(fifo)


def test_spec_larger_than_its_cap_is_refused_unparsed(tmp_path, monkeypatch):
    spec = tmp_path / "big.toml"
    spec.write_text((EXAMPLES / "paper_ring.toml").read_text() + "# " + "x" * 4000 + "\n")
    monkeypatch.setattr(spec_parse, "MAX_SPEC_BYTES", 4096)
    with pytest.raises(InputError) as info:
        load_spec(spec)
    assert "4,096" in str(info.value) and str(spec) in str(info.value)


def test_deep_toml_is_refused_naming_the_line(tmp_path, capsys):
    spec = tmp_path / "deep.toml"
    spec.write_text('[plant]\nkind = "ring"\n[synthesis]\nhorizon = ' + "[" * 5000 + "]" * 5000 + "\n")
    code = main(["compile", str(spec), "--quiet"])
    assert_one_line_exit_2(code, capsys.readouterr().err, str(spec), "line 4", "too deeply")


def test_a_byte_order_mark_is_accepted_and_stripped(tmp_path):
    """Some editors write a UTF-8 BOM first; the spec reads exactly as without it."""
    text = (EXAMPLES / "paper_ring.toml").read_bytes()
    spec = tmp_path / "bom.toml"
    spec.write_bytes(b"\xef\xbb\xbf" + text)
    plain = tmp_path / "plain.toml"
    plain.write_bytes(text)
    with_bom, without = load_spec(spec), load_spec(plain)
    assert dict(with_bom.values) == dict(without.values)


# ------------------------------------------------------------------ graph JSON for `check`

@pytest.fixture(scope="module")
def graph_doc(tmp_path_factory):
    out = tmp_path_factory.mktemp("graph") / "g.json"
    assert main(["compile", str(EXAMPLES / "paper_ring.toml"), "--quiet", "--graph-json", str(out)]) == 0
    return json.loads(out.read_text())


def _edited(doc, edit):
    doc = json.loads(json.dumps(doc))
    edit(doc)
    return doc


def _empty(doc):
    for section in ("blocks", "edges"):
        for col in doc[section]:
            doc[section][col] = 0 if col == "count" else []


GRAPH_CASES = {
    "lag -3": (lambda d: d["blocks"]["lag"].__setitem__(5, -3), ["blocks.lag", "block 5", "-3"]),
    "k -5": (lambda d: d["blocks"]["k"].__setitem__(5, -5), ["blocks.k", "block 5", "-5"]),
    "true as a block id": (lambda d: d["edges"]["src"].__setitem__(3, True), ["edges.src", "true", "position 3"]),
    "empty graph": (_empty, ["blocks.count", "no blocks"]),
    "meta shape 1e9": (lambda d: d["meta"]["A"].__setitem__("shape", [10**9, 10**9]), ["meta.A.shape", "1000000000"]),
    "meta n_states 1e9": (lambda d: d["meta"].update(n_states=10**9), ["meta.n_states", "1,000,000,000"]),
}


@pytest.mark.parametrize("case", sorted(GRAPH_CASES))
def test_check_refuses_a_hand_edited_graph_naming_the_field(graph_doc, tmp_path, capsys, case):
    edit, words = GRAPH_CASES[case]
    path = tmp_path / "g.json"
    path.write_text(json.dumps(_edited(graph_doc, edit)))
    code = main(["check", str(path)])
    assert_one_line_exit_2(code, capsys.readouterr().err, str(path), *words)


def test_check_on_deeply_nested_json_exits_2_in_one_line(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text('{"schema": "mesocircuit.graph/1", "blocks": ' + "[" * 100000 + "]" * 100000 + "}")
    proc = _run("check", path)
    peak, err = _peak_and_message(proc)
    assert_one_line_exit_2(proc.returncode, err, str(path), "too deeply")
    assert peak < 1024


def test_graph_json_over_its_cap_is_refused_unparsed(graph_doc, tmp_path, monkeypatch):
    path = tmp_path / "g.json"
    path.write_text(json.dumps(graph_doc))
    assert export_json.read_graph_json(path).n_blocks == graph_doc["blocks"]["count"]
    monkeypatch.setattr(export_json, "MAX_GRAPH_JSON_BYTES", 1000)
    with pytest.raises(InputError, match="1,000-byte limit"):
        export_json.read_graph_json(path)


# ------------------------------------------------------------------ graph files, names and excerpts

def test_an_edge_file_linked_to_a_secret_shows_only_a_short_excerpt(tmp_path, capsys):
    secret = "root:" + "s3cr3t-" * 20 + ":/root:/bin/bash"
    target = tmp_path / "passwd"
    target.write_text(secret + "\nother:x\n")
    link = tmp_path / "edges.csv"
    link.symlink_to(target)
    spec = tmp_path / "g.toml"
    spec.write_text(f'[plant]\nkind = "graph"\nedges_file = "{link.name}"\n')
    code = main(["compile", str(spec), "--quiet"])
    err = capsys.readouterr().err
    assert_one_line_exit_2(code, err, "edges.csv", "row 1")
    assert secret not in err and "s3cr3t-" * 5 not in err      # at most an excerpt of the line
    assert "other" not in err


def test_file_names_with_terminal_escapes_are_printed_escaped(tmp_path, capsys):
    name = "ring\x1b]0;owned\x07\nFAKE.csv"
    path = tmp_path / name
    path.write_text("a,b,c,d,e\n")
    with pytest.raises(InputError) as info:
        load_edge_graph(path)
    message = str(info.value)
    assert "\x1b" not in message and "\x07" not in message and "\n" not in message
    assert display_path(path) in message and "\\x1b" in message
    assert display_path(EXAMPLES / "paper_ring.toml") == str(EXAMPLES / "paper_ring.toml")   # plain names unchanged


def test_excerpt_is_short_and_escaped():
    text = "line one\x1b[31m red \x00" + "y" * 100
    shown = excerpt(text)
    assert shown.startswith("'line one\\x1b[31m") and shown.endswith("...")
    assert "\x1b" not in shown and "\x00" not in shown and shown.count("y") < EXCERPT_CHARS


def test_graph_files_over_their_cap_are_refused_unparsed(tmp_path, monkeypatch):
    big = tmp_path / "big.graphml"
    big.write_bytes(b"<graphml>" + b" " * graph_files.MAX_MARKUP_BYTES[".graphml"] + b"</graphml>")
    with pytest.raises(InputError, match="8,388,608-byte limit"):
        load_edge_graph(big)
    monkeypatch.setattr(graph_files, "MAX_EDGE_LIST_BYTES", 10)
    (tmp_path / "e.csv").write_text("0,1\n1,2\n2,0\n")
    with pytest.raises(InputError, match="10-byte limit"):
        load_edge_graph(tmp_path / "e.csv")


# ------------------------------------------------------------------ good files load as before

def test_the_example_plant_and_edge_files_still_load():
    plant = load_plant_file(EXAMPLES / "swing_grid.npz")
    with np.load(EXAMPLES / "swing_grid.npz") as data:
        dense = {k: data[k] for k in data.files}
    A = dense["A"] if "A" in dense else sp.csr_array((dense["A__data"], dense["A__indices"], dense["A__indptr"]),
                                                     shape=tuple(dense["A__shape"])).toarray()
    assert np.array_equal(plant.A.toarray(), np.asarray(A, dtype=float))
    graph = load_edge_graph(EXAMPLES / "paper_ring_edges.csv")
    assert graph.number_of_nodes() == 8 and graph.number_of_edges() == 8


def test_fortran_order_and_big_endian_members_read_like_numpy(tmp_path):
    A = np.asfortranarray(np.arange(12.0).reshape(3, 4)[:, :3] * 0.01 + np.eye(3) * 0.5)
    path = tmp_path / "f.npz"
    np.savez(path, A=A, B=B3.astype(">f8"), state_node=np.arange(3, dtype=">i4"))
    plant = load_plant_file(path)
    assert np.array_equal(plant.A.toarray(), A) and np.array_equal(plant.B.toarray(), B3)
