"""Plant files with a measurement (DESIGN.md section 9): C and sensor_node beside A, B in .npz and .mat (C
dense or sparse) give the Measurement the built-in sensed sets give, read under the same header checks,
and every wrong C or sensor_node is refused with one line naming the member."""

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

from mesocircuit.core.errors import InputError
from mesocircuit.synthesis import ring
from mesocircuit.synthesis.outfb import measurement
from mesocircuit.io.plant_files import load_output_plant_file, load_plant_file, save_plant_npz


@pytest.mark.parametrize("layout", ["npz-dense", "npz-sparse", "mat-dense", "mat-sparse"])
def test_file_C_gives_the_measurement_of_the_sensed_set(tmp_path, layout):
    paper = ring()
    want = measurement(paper, "even", sigma_v=0.1)
    C = want.C if layout.endswith("sparse") else want.C.toarray()
    if layout.startswith("npz"):
        path = tmp_path / "ring.npz"
        save_plant_npz(path, paper.A, paper.B, C=C)
    else:
        path = tmp_path / "ring.mat"
        scipy.io.savemat(path, {"A": paper.A.toarray(), "B": paper.B.toarray(),
                                "C": sp.csc_matrix(C) if sp.issparse(C) else C})
    plant, meas = load_output_plant_file(path, sigma_v=0.1)
    assert (meas.C != want.C).nnz == 0
    assert meas.sensor_node.tolist() == want.sensor_node.tolist() == [0, 2, 4, 6]   # the default: C's row nodes
    assert plant.n_states == 8 and load_plant_file(path).n_states == 8   # state feedback ignores C


def test_sensor_node_is_kept_and_a_file_without_C_has_no_measurement(tmp_path):
    paper = ring()
    path = tmp_path / "ring.npz"
    C = np.eye(8)[:2] + np.eye(8, k=1)[:2]   # sensors reading states at two nodes: placed by the file
    save_plant_npz(path, paper.A, paper.B, C=C, sensor_node=[1, 0])
    assert load_output_plant_file(path)[1].sensor_node.tolist() == [1, 0]
    save_plant_npz(tmp_path / "plain.npz", paper.A, paper.B)
    assert load_output_plant_file(tmp_path / "plain.npz")[1] is None


@pytest.mark.parametrize("extra, words", [
    (dict(C=np.ones((2, 7))), r"C has shape \(2, 7\) but the plant has 8 states"),
    (dict(C=np.ones((2, 8), complex)), r"array 'C' is complex"),
    (dict(C=np.eye(8)[:2].astype("U3")), r"array 'C' is of type"),
    (dict(C=np.eye(8)[:2], sensor_node=[0]), r"sensor_node has 1 entries but 2 were expected \(one per sensor\)"),
    (dict(C=np.eye(8)[:2], sensor_node=[0, 9]), r"sensor_node\[1\] = 9 is out of range"),
    (dict(C=np.eye(8)[:2], sensor_node=[0.5, 1]), r"sensor_node\[0\] = 0.5 is not an integer"),
    (dict(C=np.ones((1, 8))), r"C\[0, :\] reads states at nodes 0 and 7.*give sensor_node"),
    (dict(C=np.zeros((1, 8))), r"C\[0, :\] is all zero"),
    (dict(C=np.full((2, 8), np.nan)), r"C has 16 NaN or inf entries"),
    (dict(sensor_node=[0]), r"holds sensor_node but no C"),
])
def test_wrong_C_or_sensor_node_is_one_line_naming_it(tmp_path, extra, words):
    paper = ring()
    path = tmp_path / "bad.npz"
    np.savez(path, A=paper.A.toarray(), B=paper.B.toarray(), **extra)
    with pytest.raises(InputError, match=words) as info:
        load_output_plant_file(path)
    assert "\n" not in str(info.value) and "bad.npz" in str(info.value)


def test_C_whose_header_lies_is_refused_before_reading(tmp_path):
    """C is read like A and B: a member whose .npy header declares more bytes than it holds is refused."""
    import zipfile

    paper = ring()
    good = tmp_path / "good.npz"
    save_plant_npz(good, paper.A.toarray(), paper.B.toarray(), C=np.eye(8)[:4])
    bad = tmp_path / "lying.npz"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "C.npy":
                data = data.replace(b"(4, 8)", b"(9, 8)")
            dst.writestr(info, data)
    with pytest.raises(InputError, match=r"array 'C' declares shape \(9, 8\).*header does not match"):
        load_output_plant_file(bad)
