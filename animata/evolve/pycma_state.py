"""pycma's internal state as plain data and back: what lets CMA-ES resume bit for bit without pickle.

extract() walks the numeric attributes of the captured pycma objects (the strategy, its sampler,
step-size adaptation, fitness and best records, recombination weights) and returns them as plain
arrays and scalars, with a manifest of their types; arrays that alias or view one another are
recorded as such, so in-place updates after a resume reach the same places. restore() writes
them back into a freshly constructed CMAEvolutionStrategy. See docs/optimizers.md.
"""
from __future__ import annotations

import json

import numpy as np
from cma.utilities import utils as cma_utils

from animata.errors import UserError

# pycma objects whose plain-data attributes make up the resumable state (path from the ES).
_CAPTURED_OBJECTS = ("es", "es.sm", "es.adapt_sigma", "es.sigma_vec", "es.fit", "es.best",
                     "es.sp.weights")  # recombination weights: re-finalized in the first tell
_ITEMS = "__items__"  # the elements of a captured list subclass (the weights)
# attributes that are configuration, caches, logging or wall-clock time, rebuilt by the constructor
# (``ary`` and ``pop_sorted``, population-sized, are rewritten by ask()/tell() before being read)
_SKIPPED_ATTRS = {"es": {"inputargs", "inopts", "opts", "x0", "_tell2_args", "ary", "pop_sorted"}}
_PREFIX = "pycma."


def scalar(v):
    """A JSON/npz round-tripped scalar (0-d array, numpy scalar, or python) as python."""
    if isinstance(v, np.ndarray):
        return v.item()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _resolve(es, path: str):
    obj = es
    for part in path.split(".")[1:]:
        obj = getattr(obj, part)
    return obj


def _encode(value):
    """(tag, plain value) for a plain-data attribute, or None if it is not plain data."""
    if value is None:
        return "none", None
    if isinstance(value, (bool, np.bool_)):
        return ("bool" if isinstance(value, bool) else "np.bool_"), int(value)
    if isinstance(value, (int, np.integer)):
        return ("int" if isinstance(value, int) else "np.int64"), int(value)
    if isinstance(value, (float, np.floating)):
        return ("float" if type(value) is float else "np.float64"), float(value)
    if isinstance(value, str):
        return "str", value
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            return None
        # memory order matters: BLAS may round differently for C- and Fortran-ordered operands
        order = "F" if value.flags.f_contiguous and not value.flags.c_contiguous else "C"
        return (f"ndarray:{value.dtype.str}:{order}:{json.dumps(list(value.shape))}",
                np.array(value, order="C", copy=True))
    if type(value) is dict:  # small caches such as the sampler's {'c1': .., 'cmu': ..}
        if all(type(k) is str and isinstance(v, (int, float, np.integer, np.floating))
               and not isinstance(v, (bool, np.bool_)) for k, v in value.items()):
            return "dict[json]", json.dumps({k: (int(v) if isinstance(v, (int, np.integer))
                                                 else float(v)) for k, v in value.items()})
        return None
    if type(value) in (list, tuple):
        kind = "list" if type(value) is list else "tuple"
        if len(value) == 0:
            return f"{kind}[empty]", np.zeros(0)
        if all(type(v) is float for v in value):
            return f"{kind}[float]", np.array(value, dtype=np.float64)
        if all(isinstance(v, np.float64) for v in value):
            return f"{kind}[np.float64]", np.array(value, dtype=np.float64)
        if all(type(v) is bool for v in value):
            return f"{kind}[bool]", np.array(value, dtype=np.int64)
        if all(type(v) is int for v in value):
            return f"{kind}[int]", np.array(value, dtype=np.int64)
        if all(isinstance(v, np.ndarray) and v.dtype == np.float64 for v in value) \
                and len({v.shape for v in value}) == 1:
            return f"{kind}[ndarray]", np.stack(value)
    return None


def _decode(tag: str, value):
    if tag == "none":
        return None
    if tag in ("bool", "np.bool_"):
        b = bool(scalar(value))
        return b if tag == "bool" else np.bool_(b)
    if tag == "int":
        return int(scalar(value))
    if tag == "np.int64":
        return np.int64(scalar(value))
    if tag == "float":
        return float(scalar(value))
    if tag == "np.float64":
        return np.float64(scalar(value))
    if tag == "str":
        return str(scalar(value))
    if tag.startswith("ndarray:"):
        _, dtype, order, shape = tag.split(":", 3)
        arr = np.array(value, dtype=np.dtype(dtype)).reshape(json.loads(shape))
        return np.asfortranarray(arr) if order == "F" else np.ascontiguousarray(arr)
    if tag == "dict[json]":
        return json.loads(str(scalar(value)))
    kind, _, elem = tag.partition("[")
    elem = elem.rstrip("]")
    wrap = list if kind == "list" else tuple
    arr = np.asarray(value)
    if elem == "empty":
        return wrap()
    if elem == "float":
        return wrap(float(v) for v in arr.astype(np.float64).reshape(-1))
    if elem == "np.float64":
        return wrap(np.float64(v) for v in arr.astype(np.float64).reshape(-1))
    if elem == "bool":
        return wrap(bool(v) for v in arr.reshape(-1))
    if elem == "int":
        return wrap(int(v) for v in arr.reshape(-1))
    if elem == "ndarray":
        return wrap(np.array(row, dtype=np.float64) for row in arr.astype(np.float64))
    raise UserError(f"cmaes: unknown state tag {tag!r}")


def extract(es, manifest: dict) -> dict:
    """Plain-data attributes of the captured pycma objects. Arrays shared between objects
    (``es.C is es.sm.C``) are recorded as aliases, and views into another captured array
    (``es.dC`` is the diagonal of ``es.sm.C``) as views, so in-place updates after a resume
    reach the same places as before."""
    items = []
    for path in _CAPTURED_OBJECTS:
        obj = _resolve(es, path)
        skipped = _SKIPPED_ATTRS.get(path, set())
        attrs = sorted(vars(obj).items())
        if isinstance(obj, list):
            attrs.append((_ITEMS, list(obj)))
        items += [(f"{_PREFIX}{path}.{attr}", value) for attr, value in attrs
                  if attr not in skipped]
    owners = {}  # id -> key, arrays that own their (contiguous) memory
    for key, value in items:
        if (isinstance(value, np.ndarray) and value.flags.owndata
                and (value.flags.c_contiguous or value.flags.f_contiguous)
                and value.dtype.kind in "biuf" and id(value) not in owners):
            owners[id(value)] = key
    owner_arrays = {k: v for k, v in items if owners.get(id(v)) == k}
    out: dict = {}
    for key, value in items:
        if isinstance(value, np.ndarray) and id(value) in owners and owners[id(value)] != key:
            manifest[key] = "alias:" + owners[id(value)]
            continue
        if isinstance(value, np.ndarray) and not value.flags.owndata:
            base_key = next((k for k, b in owner_arrays.items()
                             if b.dtype == value.dtype and np.shares_memory(b, value)), None)
            if base_key is not None:
                base = owner_arrays[base_key]
                offset = (value.__array_interface__["data"][0]
                          - base.__array_interface__["data"][0])
                layout = [offset, list(value.shape), list(value.strides),
                          bool(value.flags.writeable)]
                manifest[key] = f"view:{base_key}:{json.dumps(layout)}"
                continue
        enc = _encode(value)
        if enc is None:
            continue
        tag, plain = enc
        manifest[key] = tag
        if plain is not None:
            out[key] = plain
    return out


def restore(es, manifest: dict, state: dict) -> None:
    restored: dict[str, object] = {}

    def derived(k):
        return manifest[k].startswith(("alias:", "view:"))

    for key in sorted(manifest, key=derived):  # owners first, then aliases and views
        tag = manifest[key]
        path, _, attr = key[len(_PREFIX):].rpartition(".")
        obj = _resolve(es, path)
        if tag.startswith("alias:"):
            value = restored[tag[len("alias:"):]]
        elif tag.startswith("view:"):
            base_key, layout = tag[len("view:"):].split(":", 1)
            offset, shape, strides, writeable = json.loads(layout)
            base = restored[base_key]
            value = np.ndarray(tuple(shape), dtype=base.dtype, buffer=base, offset=offset,
                               strides=tuple(strides))
            value.flags.writeable = bool(writeable) and base.flags.writeable
        else:
            value = _decode(tag, state.get(key))
        restored[key] = value
        if attr == _ITEMS:
            obj[:] = value
        else:
            vars(obj)[attr] = value
    if not hasattr(es, "timer"):  # pycma creates its wall-clock timer in the first ask()
        es.timer = cma_utils.ElapsedWCTime()
