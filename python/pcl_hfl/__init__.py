# SPDX-License-Identifier: BSD-3-Clause
"""HOTFormerLoc lidar place recognition on the CPU, from Python.

The pcl_hfl C++ library (no CUDA, no LibTorch) behind numpy arrays::

    import numpy as np, pcl_hfl
    model = pcl_hfl.Model()                          # the shipped default model
    points = pcl_hfl.read_pcd("scan.pcd")            # (N, 3) float32
    d = model.describe(points)                       # (256,) float32, as pcl_hfl_describe writes it

Descriptors equal pcl_hfl_describe's bit for bit; the library's errors arrive as pcl_hfl.Error subclasses with the
library's one-line messages (InvalidInputError is also a ValueError, IOError an OSError). The GIL is released while
the library computes. Walk-through: docs/python.md.
"""
from ._pcl_hfl import (
    ClothSimulationOptions,
    CoordinateSystem,
    DescriptorSet,
    Error,
    FormatError,
    Index,
    IndexParams,
    InvalidInputError,
    IOError,
    Match,
    Model,
    ModelError,
    ModelIdentity,
    PlaceRecognizer,
    PreprocessingOptions,
    VerifierOptions,
    describe_files,
    describe_targets,
    get_num_threads,
    ground_mask,
    presets,
    read_descriptors,
    read_pcd,
    set_num_threads,
    verify,
    voxel_downsample,
    write_descriptors,
    write_pcd,
)
from .evaluation import Evaluation, evaluate

__version__ = "0.2.0"

__all__ = [
    "ClothSimulationOptions", "CoordinateSystem", "DescriptorSet", "Error", "Evaluation", "FormatError", "Index",
    "IndexParams", "InvalidInputError", "IOError", "Match", "Model", "ModelError", "ModelIdentity",
    "PlaceRecognizer", "PreprocessingOptions", "VerifierOptions", "describe_files", "describe_targets", "evaluate",
    "get_num_threads", "ground_mask", "presets", "read_descriptors", "read_pcd", "set_num_threads", "verify",
    "voxel_downsample", "write_descriptors", "write_pcd",
]
