#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Loads an official-layout dataset pickle with Python's own pickle module, as the official HOTFormerLoc code does
(`pickle.load`), and prints its content as one JSON line, so a test can compare it with what pcl_hfl wrote.

`datasets.base_datasets.TrainingTuple` is a stand-in class with the official fields (the official code's class is
a plain class whose attributes pickle restores the same way). numpy is used when it is installed; otherwise a
minimal stand-in module provides exactly numpy.dtype, numpy.core.numeric._frombuffer and
numpy.core.multiarray.scalar, checking every argument as numpy would need it. The JSON says which ran.
Exits 1 with a message on the first violation.

Usage: dataset_pickle_check.py FILE
"""
import json
import pickle
import struct
import sys
import types

FORMATS = {"f8": "d", "f4": "f", "i8": "q", "i4": "i", "i2": "h", "i1": "b", "u1": "B", "b1": "?"}


def fail(why):
    print(f"dataset_pickle_check: {why}", file=sys.stderr)
    sys.exit(1)


def install_numpy_standin():
    class dtype:
        def __init__(self, code, align, copy):
            if code not in FORMATS or align is not False or copy is not True:
                fail(f"numpy.dtype{(code, align, copy)} is not what numpy pickles")
            self.code, self.byteorder = code, None

        def __setstate__(self, state):
            if not isinstance(state, tuple) or len(state) != 8 or state[0] != 3 or state[2:5] != (None, None, None):
                fail(f"numpy.dtype state {state!r}")
            if state[1] not in ("<", "|") or (state[1] == "|") != (struct.calcsize(FORMATS[self.code]) == 1):
                fail(f"byte order {state[1]!r} for {self.code}")
            self.byteorder = state[1]

    class ndarray:
        def __init__(self, values, dt, shape):
            self.values, self.dtype, self.shape = values, dt, shape

        def tolist(self):
            return list(self.values)

    def _frombuffer(buf, dt, shape, order):
        if not isinstance(buf, (bytes, bytearray)) or not isinstance(dt, dtype) or dt.byteorder is None:
            fail("_frombuffer without a buffer and a built dtype")
        if not isinstance(shape, tuple) or not all(isinstance(n, int) for n in shape) or order != "C":
            fail(f"_frombuffer shape {shape!r} order {order!r}")
        count = 1
        for n in shape:
            count *= n
        fmt = "<%d%s" % (count, FORMATS[dt.code])
        if struct.calcsize(fmt) != len(buf):
            fail(f"{len(buf)} bytes for {count} elements of {dt.code}")
        return ndarray(struct.unpack(fmt, bytes(buf)), dt, shape)

    def scalar(dt, data):
        if not isinstance(dt, dtype) or not isinstance(data, bytes):
            fail("scalar without a dtype and bytes")
        return struct.unpack("<" + FORMATS[dt.code], data)[0]

    numpy = types.ModuleType("numpy")
    core = types.ModuleType("numpy.core")
    numeric = types.ModuleType("numpy.core.numeric")
    multiarray = types.ModuleType("numpy.core.multiarray")
    numpy.dtype, numpy.ndarray, numpy.core = dtype, ndarray, core
    core.numeric, core.multiarray = numeric, multiarray
    numeric._frombuffer, multiarray.scalar = _frombuffer, scalar
    sys.modules.update({"numpy": numpy, "numpy.core": core, "numpy.core.numeric": numeric,
                        "numpy.core.multiarray": multiarray})


class TrainingTuple:
    # The official datasets/base_datasets.py class: id, timestamp, rel_scan_filepath, positives, non_negatives,
    # position.
    def __init__(self, id, timestamp, rel_scan_filepath, positives, non_negatives, position):
        self.id, self.timestamp, self.rel_scan_filepath = id, timestamp, rel_scan_filepath
        self.positives, self.non_negatives, self.position = positives, non_negatives, position


def install_training_tuple():
    datasets = types.ModuleType("datasets")
    base = types.ModuleType("datasets.base_datasets")
    base.TrainingTuple = TrainingTuple
    datasets.base_datasets = base
    sys.modules.update({"datasets": datasets, "datasets.base_datasets": base})


def array(value, code, what):
    dt = getattr(value, "dtype", None)
    if type(value).__name__ != "ndarray" or (dt.code if hasattr(dt, "code") else dt.str[1:]) != code:
        fail(f"{what} is not a numpy array of {code}")
    return value.tolist()


def main():
    if len(sys.argv) != 2:
        fail("usage: dataset_pickle_check.py FILE")
    try:
        import numpy  # noqa: F401
        which = "numpy"
    except ImportError:
        install_numpy_standin()
        which = "stand-in"
    install_training_tuple()
    with open(sys.argv[1], "rb") as f:
        data = pickle.load(f)
    if isinstance(data, dict):
        tuples = []
        for key, t in data.items():
            if not isinstance(t, TrainingTuple) or key != t.id:
                fail(f"entry {key!r} is not a TrainingTuple with that id")
            if not isinstance(t.timestamp, int) or not isinstance(t.rel_scan_filepath, str):
                fail(f"tuple {key}: timestamp/path types")
            tuples.append({"id": t.id, "timestamp": t.timestamp, "rel": t.rel_scan_filepath,
                           "positives": array(t.positives, "i8", "positives"),
                           "non_negatives": array(t.non_negatives, "i8", "non_negatives"),
                           "position": array(t.position, "f8", "position")})
        print(json.dumps({"numpy": which, "kind": "training", "tuples": tuples}))
    elif isinstance(data, list):
        sets = []
        for s in data:
            if not isinstance(s, dict) or list(s.keys()) != list(range(len(s))):
                fail("a set is not a dict keyed 0..n-1")
            elements = []
            for e in s.values():
                if not isinstance(e["query"], str):
                    fail("query is not a str")
                neighbours = {str(k): v for k, v in e.items() if isinstance(k, int)}
                if not all(isinstance(v, list) for v in neighbours.values()):
                    fail("neighbour lists are not lists")
                elements.append({"query": e["query"], "northing": float(e["northing"]),
                                 "easting": float(e["easting"]), "neighbours": neighbours})
            sets.append(elements)
        print(json.dumps({"numpy": which, "kind": "evaluation", "sets": sets}))
    else:
        fail(f"top level is a {type(data).__name__}")


main()
