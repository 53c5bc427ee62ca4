#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Reads a torch.save zip archive the way torch.load does, without PyTorch: Python's zipfile (which verifies every
record's CRC-32) and pickle, with torch's persistent-load protocol and only the globals that torch.load's
weights_only unpickler (the default since torch 2.6) accepts. Then checks what Module.load_state_dict and
Optimizer.load_state_dict need. Prints one JSON summary line; exits 1 with a message on the first violation.

With --numbers, also prints the numbers the checkpoint tests compare the C++ reader with: for the (model) state
dict its key count, element count, the sum of every float32 value, the first 4 values of the first tensor, the
first 3 of the 101st, and the size and first value of the last (read here with struct, independently of pcl_hfl).

Usage: torch_archive_check.py [--numbers] FILE
"""
import collections
import json
import pickle
import struct
import sys
import zipfile

ELEMENT_SIZE = {"FloatStorage": 4, "DoubleStorage": 8, "HalfStorage": 2, "BFloat16Storage": 2, "LongStorage": 8,
                "IntStorage": 4, "ShortStorage": 2, "CharStorage": 1, "ByteStorage": 1, "BoolStorage": 1}


class Tensor:
    def __init__(self, storage, offset, size, stride):
        self.storage, self.offset, self.size, self.stride = storage, offset, tuple(size), tuple(stride)
        extent = offset + sum((n - 1) * s for n, s in zip(self.size, self.stride)) + 1 if all(self.size) else offset
        if extent > storage["numel"]:
            fail(f"tensor view {self.size}/{self.stride}+{offset} exceeds its storage of {storage['numel']}")

    def numel(self):
        n = 1
        for d in self.size:
            n *= d
        return n

    def values(self, count=None):
        """The first `count` (all) float32 values in row-major order of the view."""
        if self.storage["type"] != "FloatStorage":
            fail(f"--numbers reads float32 tensors, not {self.storage['type']}")
        n = self.numel() if count is None else min(count, self.numel())
        out = []
        for k in range(n):
            index, rest = [], k
            for d in reversed(self.size):
                index.append(rest % d)
                rest //= d
            element = self.offset + sum(i * s for i, s in zip(reversed(index), self.stride))
            out.append(struct.unpack_from("<f", self.storage["data"], 4 * element)[0])
        return out


def fail(why):
    print(f"torch_archive_check: {why}", file=sys.stderr)
    sys.exit(1)


def rebuild_tensor_v2(storage, storage_offset, size, stride, requires_grad, backward_hooks, metadata=None):
    return Tensor(storage, storage_offset, size, stride)


def rebuild_parameter(data, requires_grad, backward_hooks):
    return data


def load(path):
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        prefixes = {n.split("/", 1)[0] for n in names}
        if len(prefixes) != 1:
            fail(f"records under several top folders: {sorted(prefixes)}")
        prefix = prefixes.pop() + "/"
        for required in ("data.pkl", "version"):  # PyTorchStreamReader refuses an archive without 'version'
            if prefix + required not in names:
                fail(f"no '{required}' record")
        if prefix + "byteorder" in names and zf.read(prefix + "byteorder") != b"little":
            fail("byteorder is not 'little'")
        storages = {}

        class Unpickler(pickle.Unpickler):
            def find_class(self, module, name):
                if module == "collections" and name == "OrderedDict":
                    return collections.OrderedDict
                if module == "torch._utils" and name == "_rebuild_tensor_v2":
                    return rebuild_tensor_v2
                if module == "torch._utils" and name == "_rebuild_parameter":
                    return rebuild_parameter
                if module == "torch" and name in ELEMENT_SIZE:
                    return name
                fail(f"global {module}.{name} is not accepted by torch.load(weights_only=True)")

            def persistent_load(self, pid):
                if not isinstance(pid, tuple) or len(pid) != 5 or pid[0] != "storage":
                    fail(f"persistent id {pid!r} is not a storage")
                _, storage_type, key, location, numel = pid
                if location != "cpu":
                    fail(f"storage {key} on {location}")
                if key not in storages:
                    data = zf.read(prefix + "data/" + key)  # zipfile checks the CRC-32
                    if len(data) != numel * ELEMENT_SIZE[storage_type]:
                        fail(f"storage {key}: {len(data)} bytes for {numel} x {storage_type}")
                    storages[key] = {"type": storage_type, "numel": numel, "data": data}
                return storages[key]

        with zf.open(prefix + "data.pkl") as f:
            return Unpickler(f).load(), len(storages)


def check_state_dict(sd, what):
    if not isinstance(sd, collections.OrderedDict):
        fail(f"{what} is a {type(sd).__name__}, not an OrderedDict")
    meta = getattr(sd, "_metadata", None)  # Module.load_state_dict reads it
    if not isinstance(meta, dict) or "" not in meta:
        fail(f"{what} lacks _metadata with the root prefix")
    for key, value in sd.items():
        if not isinstance(key, str) or not isinstance(value, Tensor):
            fail(f"{what}: {key!r} is not a name mapped to a tensor")
        module = key.rsplit(".", 1)[0] if "." in key else ""
        if module not in meta or meta[module].get("version") != 1:
            fail(f"{what}: no _metadata version for module prefix '{module}'")
    return {"keys": len(sd), "numel": sum(t.numel() for t in sd.values()),
            "first": [next(iter(sd)), list(next(iter(sd.values())).size)] if sd else None}


def check_optimizer(opt, model):
    groups = opt.get("param_groups")
    state = opt.get("state")
    if not isinstance(groups, list) or not isinstance(state, dict):
        fail("optimiser state lacks 'state' or 'param_groups'")
    ids = []
    for g in groups:
        for key in ("params", "lr", "betas", "eps", "weight_decay"):
            if key not in g:
                fail(f"param group lacks '{key}'")
        ids += g["params"]
    sizes = [t.numel() for t in model.values()]
    if len(ids) != len(sizes):
        fail(f"param groups cover {len(ids)} parameters, the model has {len(sizes)}")
    for i, s in state.items():
        if i not in ids:
            fail(f"state for unknown parameter id {i}")
        for key in ("step", "exp_avg", "exp_avg_sq"):
            if key not in s:
                fail(f"state {i} lacks '{key}'")
        if s["exp_avg"].numel() != sizes[ids.index(i)]:
            fail(f"state {i} has {s['exp_avg'].numel()} values for a parameter of {sizes[ids.index(i)]}")
    return {"groups": len(groups), "states": len(state)}


def numbers(sd):
    tensors = list(sd.values())
    return {"keys": len(sd), "numel": sum(t.numel() for t in tensors),
            "sum": sum(sum(t.values()) for t in tensors),
            "first_values": tensors[0].values(4), "key100_values": tensors[100].values(3) if len(tensors) > 100 else [],
            "last_size": list(tensors[-1].size), "last_first_value": tensors[-1].values(1)}


def main():
    args = sys.argv[1:]
    want_numbers = args[:1] == ["--numbers"]
    if want_numbers:
        args = args[1:]
    if len(args) != 1:
        fail("usage: torch_archive_check.py [--numbers] FILE")
    top, num_storages = load(args[0])
    summary = {"storages": num_storages}
    if isinstance(top, collections.OrderedDict):
        summary["state_dict"] = check_state_dict(top, "the state dict")
    elif isinstance(top, dict) and "model_state_dict" in top:
        summary["state_dict"] = check_state_dict(top["model_state_dict"], "model_state_dict")
        summary["epoch"] = top.get("epoch")
        for key in ("optim_state_dict", "optimizer_state_dict"):
            if top.get(key):  # the parity fixtures carry an empty placeholder
                summary["optimizer"] = check_optimizer(top[key], top["model_state_dict"])
        if "model_ema_state_dict" in top:
            summary["ema"] = check_state_dict(top["model_ema_state_dict"], "model_ema_state_dict")
        sched = top.get("sched_state_dict")
        if sched is not None:
            if "_schedulers" not in sched or any("lr_lambdas" not in s and "milestones" not in s
                                                 for s in sched["_schedulers"]):
                fail("sched_state_dict is not a SequentialLR state (SequentialLR.load_state_dict pops '_schedulers')")
            summary["scheduler_last_epoch"] = sched["last_epoch"]
    else:
        fail(f"top level is a {type(top).__name__}, neither a state dict nor a training checkpoint")
    if want_numbers:
        summary["numbers"] = numbers(top if isinstance(top, collections.OrderedDict) else top["model_state_dict"])
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
