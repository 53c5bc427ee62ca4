# SPDX-License-Identifier: BSD-3-Clause
"""ground_mask against the reference CSF's labels, voxel_downsample against its definition, PCD and .desc files."""
import json
import os

import numpy as np
import pytest

import pcl_hfl
from conftest import bits, require_shared, run_tool


def test_ground_mask_equals_the_reference_csf_label_for_label():
    fixtures = require_shared("fixtures/csf")
    settings = json.load(open(os.path.join(fixtures, "fixture.json")))["settings"]
    for case, run in (("samp11", "paper"), ("samp52", "res0.5_rig3")):
        points = pcl_hfl.read_pcd(os.path.join(fixtures, case + ".pcd"))
        s = settings[run]
        o = pcl_hfl.ClothSimulationOptions(cloth_resolution=s["cloth_resolution"], rigidness=s["rigidness"],
                                           class_threshold=s["class_threshold"], time_step=s["time_step"],
                                           iterations=s["interations"], slope_smoothing=s["bSloopSmooth"])
        want = np.loadtxt(os.path.join(fixtures, f"{case}.{run}.labels.txt"), dtype=np.uint8).astype(bool)
        got = pcl_hfl.ground_mask(points, o)
        assert got.dtype == bool and got.shape == (len(points),)
        np.testing.assert_array_equal(got, want, err_msg=f"{case} {run}")
    paper = pcl_hfl.ClothSimulationOptions.hotformerloc()
    assert (paper.cloth_resolution, paper.rigidness, paper.class_threshold) == (1.0, 2, 0.5)


def test_ground_mask_errors():
    with pytest.raises(pcl_hfl.InvalidInputError):
        pcl_hfl.ground_mask(np.zeros((0, 3)))
    with pytest.raises(pcl_hfl.InvalidInputError):
        pcl_hfl.ground_mask(np.array([[0.0, 0.0, np.nan]]))
    with pytest.raises(pcl_hfl.InvalidInputError):
        pcl_hfl.ground_mask(np.zeros((4, 3)), pcl_hfl.ClothSimulationOptions(cloth_resolution=-1.0))


def voxel_reference(points, leaf):
    """Open3D's voxel_down_sample as voxel_downsample_core.h defines it, in numpy (double accumulation)."""
    p = points.astype(np.float64)
    origin = p.min(axis=0) - leaf / 2
    keys = np.floor((p - origin) / leaf).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # voxels in the order of their first point
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    voxel_of = rank[inverse.ravel()]
    sums = np.zeros((len(order), 3))
    np.add.at(sums, voxel_of, p)
    counts = np.bincount(voxel_of)
    return (sums / counts[:, None]).astype(np.float32), voxel_of


def test_voxel_downsample_is_its_definition(hku_scans):
    points = pcl_hfl.read_pcd(hku_scans[10])
    got, voxel_of = pcl_hfl.voxel_downsample(points, 0.5, return_voxels=True)
    want, want_voxel_of = voxel_reference(points, 0.5)
    np.testing.assert_array_equal(voxel_of, want_voxel_of)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)
    with_nan = np.vstack([points[:5], [[np.nan, 0, 0]]]).astype(np.float32)
    _, v = pcl_hfl.voxel_downsample(with_nan, 1.0, return_voxels=True)
    assert v[-1] == -1
    with pytest.raises(pcl_hfl.InvalidInputError):
        pcl_hfl.voxel_downsample(points, 0.0)


def numpy_binary_pcd(path):
    """x, y, z of a binary PCD whose fields are all 4-byte floats, read with numpy alone."""
    with open(path, "rb") as f:
        header = {}
        while True:
            line = f.readline().decode().strip()
            key, *values = line.split()
            header[key] = values
            if key == "DATA":
                break
        fields = header["FIELDS"]
        assert header["DATA"] == ["binary"] and set(header["SIZE"]) == {"4"} and set(header["TYPE"]) == {"F"}
        data = np.frombuffer(f.read(), np.float32).reshape(-1, len(fields))
    return data[:, [fields.index(c) for c in "xyz"]]


def test_read_pcd_reads_what_is_in_the_file(hku_scans):
    points = pcl_hfl.read_pcd(hku_scans[0])
    want = numpy_binary_pcd(hku_scans[0])
    want = want[np.isfinite(want).all(axis=1)]
    np.testing.assert_array_equal(bits(points), bits(want))
    utm = require_shared("data/pcd_samples/pcl_data_terrain/samp11-utm.pcd")
    centred, origin = pcl_hfl.read_pcd(utm, return_origin=True)
    assert np.abs(centred).max() < 1e4 and abs(origin[1]) > 1e6


def test_write_pcd_round_trips_and_the_tool_reads_it(model, hku_scans, tmp_path):
    points = pcl_hfl.read_pcd(hku_scans[1])
    intensity = np.linspace(0, 1, len(points), dtype=np.float32)
    path = tmp_path / "cloud.pcd"
    pcl_hfl.write_pcd(path, points, intensity=intensity)
    np.testing.assert_array_equal(bits(pcl_hfl.read_pcd(path)), bits(points))
    run_tool("pcl_hfl_describe", "-q", path, tmp_path / "cloud.desc")
    np.testing.assert_array_equal(bits(pcl_hfl.read_descriptors(tmp_path / "cloud.desc").data[0]),
                                  bits(model.describe(points)))
    with pytest.raises(pcl_hfl.InvalidInputError):
        pcl_hfl.write_pcd(tmp_path / "bad.pcd", points, intensity=intensity[:-1])


def test_pcd_errors(tmp_path):
    with pytest.raises(pcl_hfl.IOError) as e:
        pcl_hfl.read_pcd(tmp_path / "missing.pcd")
    assert "missing.pcd" in str(e.value)
    (tmp_path / "bad.pcd").write_text("VERSION .7\nFIELDS a b\n")
    with pytest.raises(pcl_hfl.FormatError):
        pcl_hfl.read_pcd(tmp_path / "bad.pcd")


def test_desc_files_round_trip_in_every_format(hku_cli, tmp_path):
    s = pcl_hfl.read_descriptors(hku_cli[1])
    assert s.data.flags.writeable is False and len(s) == len(s.names)
    for fmt, name in (("desc", "a.desc"), ("pcd", "a.desc.pcd")):
        pcl_hfl.write_descriptors(tmp_path / name, s, format=fmt)
        back = pcl_hfl.read_descriptors(tmp_path / name)
        assert back.names == s.names and back.model == s.model
        np.testing.assert_array_equal(bits(back.data), bits(s.data))
    assert (tmp_path / "a.desc").read_bytes() == open(hku_cli[1], "rb").read()
    pcl_hfl.write_descriptors(tmp_path / "a.txt", s, format="text")
    first = (tmp_path / "a.txt").read_text().splitlines()[0].split()
    assert first[0] == s.names[0] and np.float32(first[1]) == s.data[0, 0]
    with pytest.raises(pcl_hfl.InvalidInputError):
        pcl_hfl.Index(pcl_hfl.read_descriptors([tmp_path / "a.desc", tmp_path / "a.desc.pcd"]))


def test_desc_errors(hku_cli, tmp_path):
    good = open(hku_cli[1], "rb").read()
    (tmp_path / "cut.desc").write_bytes(good[: len(good) // 2])
    with pytest.raises(pcl_hfl.FormatError):
        pcl_hfl.read_descriptors(tmp_path / "cut.desc")
    flipped = bytearray(good)
    flipped[len(good) // 2] ^= 0xFF
    (tmp_path / "flip.desc").write_bytes(bytes(flipped))
    with pytest.raises(pcl_hfl.FormatError):
        pcl_hfl.read_descriptors(tmp_path / "flip.desc")
    s = pcl_hfl.read_descriptors(hku_cli[1])
    with pytest.raises(pcl_hfl.InvalidInputError):
        pcl_hfl.DescriptorSet(["a", "a"], s.data[:2], s.model)
    with pytest.raises(pcl_hfl.InvalidInputError):
        pcl_hfl.DescriptorSet(["a"], np.full((1, 256), np.nan, np.float32), s.model)
    with pytest.raises(pcl_hfl.InvalidInputError):
        pcl_hfl.write_descriptors(tmp_path / "x", s, format="xml")
