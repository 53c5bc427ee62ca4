# SPDX-License-Identifier: BSD-3-Clause
"""Model: descriptors bit for bit pcl_hfl_describe's, the input layouts, the errors."""
import os
import subprocess
import sys

import numpy as np
import pytest

import pcl_hfl
from conftest import ROOT, bits, require_shared, run_tool


def test_describe_equals_pcl_hfl_describe_bit_for_bit(model, hku_cli):
    paths, db = hku_cli
    cli = pcl_hfl.read_descriptors(db)
    assert cli.names == paths
    assert cli.model == model.identity
    ours = np.stack([model.describe(pcl_hfl.read_pcd(p)) for p in paths[:12]])
    assert ours.shape == (12, 256) and ours.dtype == np.float32
    np.testing.assert_array_equal(bits(ours), bits(cli.data[:12]))


def test_written_desc_files_equal_the_tools_byte_for_byte(model, hku_scans, tmp_path):
    inputs = hku_scans[100:103]
    run_tool("pcl_hfl_describe", "-q", *inputs, tmp_path)
    for p in inputs:
        stem = os.path.basename(p)[: -len(".pcd")]
        mine = tmp_path / (stem + ".py.desc")
        one = pcl_hfl.DescriptorSet([p], model.describe(pcl_hfl.read_pcd(p))[None, :], model.identity)
        pcl_hfl.write_descriptors(mine, one)
        assert mine.read_bytes() == (tmp_path / (stem + ".desc")).read_bytes()


def test_describe_files_is_the_tools_job(hku_scans, tmp_path):
    inputs = hku_scans[200:204]
    (tmp_path / "cli").mkdir()
    (tmp_path / "py").mkdir()
    run_tool("pcl_hfl_describe", "-q", *inputs, tmp_path / "cli")
    s = pcl_hfl.describe_files(inputs, tmp_path / "py")
    assert (s["done"], s["skipped"], s["failed"]) == (4, 0, 0)
    for p in inputs:
        name = os.path.basename(p).replace(".pcd", ".desc")
        assert (tmp_path / "py" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes()
    again = pcl_hfl.describe_files(inputs, tmp_path / "py", resume=True)
    assert (again["done"], again["skipped"]) == (0, 4)
    assert pcl_hfl.describe_targets(inputs, tmp_path / "py") == [
        str(tmp_path / "py" / os.path.basename(p).replace(".pcd", ".desc")) for p in inputs]


def test_a_failed_input_is_counted_and_named(hku_scans, tmp_path):
    bad = tmp_path / "broken.pcd"
    bad.write_text("not a pcd\n")
    s = pcl_hfl.describe_files([hku_scans[0], str(bad)], tmp_path)
    assert (s["done"], s["failed"]) == (1, 1)
    assert len(s["messages"]) == 1 and s["messages"][0].startswith("error: ") and str(bad) in s["messages"][0]


def test_batches_equal_the_tools_batches(model, hku_cli, tmp_path):
    paths, _ = hku_cli
    paths = paths[:6]
    listing = tmp_path / "list.txt"
    listing.write_text("\n".join(paths) + "\n")
    run_tool("pcl_hfl_describe", "-q", "--combine", "--batch-size", 3, "--list", listing, tmp_path / "b3.desc")
    clouds = [pcl_hfl.read_pcd(p) for p in paths]
    np.testing.assert_array_equal(bits(model.describe_batch(clouds, batch_size=3)),
                                  bits(pcl_hfl.read_descriptors(tmp_path / "b3.desc").data))
    singles = model.describe_batch(clouds)
    np.testing.assert_array_equal(bits(singles), bits(np.stack([model.describe(c) for c in clouds])))
    assert not np.array_equal(bits(singles[1:]), bits(model.describe_batch(clouds, batch_size=3)[1:]))


def test_every_input_layout_gives_the_same_descriptor(model, hku_scans):
    points = pcl_hfl.read_pcd(hku_scans[7])
    reference = model.describe(points)
    with_intensity = np.hstack([points, np.arange(len(points), dtype=np.float32)[:, None]])
    layouts = {
        "float64": points.astype(np.float64),               # float32 values are exact in float64
        "(N, 4) C-contiguous": with_intensity,
        "column slice": with_intensity[:, :3],
        "Fortran order": np.asfortranarray(points),
        "every row of a strided view": np.repeat(points, 2, axis=0)[::2],
    }
    for name, array in layouts.items():
        np.testing.assert_array_equal(bits(model.describe(array)), bits(reference), err_msg=name)


def test_prepare_is_the_preprocessing(model, hku_scans):
    points = pcl_hfl.read_pcd(hku_scans[3])
    prepared = model.prepare(points)
    assert prepared.shape[1] == 3 and 0 < len(prepared) <= len(points)
    assert np.abs(prepared).max() <= 1.0
    assert model.preprocessing.normalize is True and model.preprocessing.coordinates == "cartesian"
    # the default model normalizes about the sensor (models/README.md): scaled by its 30 m crop, not re-centred
    assert model.preprocessing.normalization_centre == "sensor" and model.preprocessing.crop_radius == 30.0


def test_options_rebuild_the_same_model(model, hku_scans):
    again = pcl_hfl.Model(**model.options)
    assert again.identity == model.identity
    # The default model's [MODEL] config file and weights given by path: the same network (identities compare by
    # digest), the same descriptors.
    by_path = pcl_hfl.Model(config=os.path.join(ROOT, "models", "default.cfg"),
                            weights=os.path.join(ROOT, "models", "default.pth"))
    assert by_path.identity == model.identity and by_path.identity.preset == ""
    points = pcl_hfl.read_pcd(hku_scans[5])
    np.testing.assert_array_equal(bits(by_path.describe(points)), bits(model.describe(points)))
    assert "default" in pcl_hfl.presets()
    random = pcl_hfl.Model(random_weights=True, seed=3)
    assert random.identity != model.identity and random.identity.weights_hash == "random-seed-3"


@pytest.mark.parametrize("points, message", [
    (np.zeros((0, 3), np.float32), "empty cloud"),
    (np.array([[0, 0, np.nan], [1, 2, 3]], np.float32), "cloud contains NaN or Inf coordinates"),
    (np.array([[0, 0, np.inf], [1, 2, 3]]), "cloud contains NaN or Inf coordinates"),
    (np.zeros((5, 2), np.float32), "points must have shape (N, 3)"),
    (np.zeros(6, np.float32), "points must have shape (N, 3)"),
    (np.zeros((5, 3), np.complex64), "points must be real numbers"),
    ([[0.0, 1.0, 2.0]], "points must be a numpy array"),
])
def test_bad_clouds_raise_invalid_input(model, points, message):
    with pytest.raises(pcl_hfl.InvalidInputError) as e:
        model.describe(points)
    assert str(e.value).startswith(message)
    assert isinstance(e.value, ValueError) and isinstance(e.value, pcl_hfl.Error)


def test_model_errors_carry_the_tools_messages(tmp_path):
    missing = tmp_path / "missing.pth"
    r = run_tool("pcl_hfl_describe", "--weights", missing, require_shared("data/hku_livox_loop1/scans/000000.pcd"),
                 tmp_path / "x.desc", check=False)
    assert r.returncode != 0
    with pytest.raises(pcl_hfl.Error) as e:
        pcl_hfl.Model(weights=missing)
    assert isinstance(e.value, pcl_hfl.IOError) and isinstance(e.value, OSError)
    assert "pcl_hfl_describe: error: " + str(e.value) + "\n" == r.stderr
    with pytest.raises(pcl_hfl.ModelError):
        pcl_hfl.Model(preset="no-such-preset")
    with pytest.raises(pcl_hfl.InvalidInputError, match="fp32 or bf16|fp32"):
        pcl_hfl.Model(precision="fp16")
    with pytest.raises(pcl_hfl.InvalidInputError, match="coordinates must be cartesian or cylindrical"):
        pcl_hfl.Model(coordinates="polar")


def test_import_does_not_load_libtorch():
    code = "import pcl_hfl; print(open('/proc/self/maps').read())"
    maps = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "_pcl_hfl" in maps and "libpcl_hfl_inference" in maps
    assert "libtorch" not in maps and "libpcl_hfl_training" not in maps
