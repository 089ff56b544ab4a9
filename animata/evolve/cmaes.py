"""CMA-ES (pycma) behind the project's ask/tell interface, with exact resume without pickle.

pycma minimises, the project maximises: tell() passes ``-fitness``.

Bounds. pycma runs *unbounded* in genotype space; ask() maps each sampled genotype into
[lo, hi] with pycma's own ``BoundTransform`` (a smooth piecewise linear/quadratic map, the
identity on [lo + 0.1, hi - 0.1] for the default [-1, 1]) and tell() hands pycma back the
genotypes it sampled. This is what pycma's ``bounds`` option does internally; doing it here
keeps pycma's genotype identical to its phenotype, so nothing depends on its solution archives.

Randomness. pycma samples through its ``randn`` option; we give every instance its own
``numpy.random.Generator`` (PCG64 seeded with ``seed``) and pass ``seed=nan`` and
``CMA_mirrors=0`` so pycma never seeds or draws from numpy's global RNG.

Resume. state() extracts pycma's internal numeric state (mean, sigma, C/B/D or the diagonal
decoding, evolution paths, CSA state, counters, fitness history, ...) as plain arrays and
scalars, plus the generator state. from_state() builds a fresh CMAEvolutionStrategy with the
same options and writes those values back, so the resumed optimizer continues bit for bit.
See docs/optimizers.md.
"""
from __future__ import annotations

import json
import math

import cma
import numpy as np
from cma.boundary_handler import BoundTransform
from cma.utilities import utils as cma_utils

from animata.errors import UserError

STATE_FORMAT = "animata.cmaes/1"
DIAGONAL_ABOVE = 200  # automatic separable CMA for more genes than this

# pycma objects whose plain-data attributes make up the resumable state (path from the ES).
_CAPTURED_OBJECTS = ("es", "es.sm", "es.adapt_sigma", "es.sigma_vec", "es.fit", "es.best",
                     "es.sp.weights")  # recombination weights: re-finalized in the first tell
_ITEMS = "__items__"  # the elements of a captured list subclass (the weights)
# attributes that are configuration, caches, logging or wall-clock time, rebuilt by the constructor
# (``ary`` and ``pop_sorted``, population-sized, are rewritten by ask()/tell() before being read)
_SKIPPED_ATTRS = {"es": {"inputargs", "inopts", "opts", "x0", "_tell2_args", "ary", "pop_sorted"}}
_PREFIX = "pycma."


def _gen_from_seed(seed: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(seed))


def _scalar(v):
    """A JSON/npz round-tripped scalar (0-d array, numpy scalar, or python) as python."""
    if isinstance(v, np.ndarray):
        return v.item()
    if isinstance(v, np.generic):
        return v.item()
    return v


class CMAES:
    """CMA-ES over genomes in [bounds[0], bounds[1]]^n_genes, maximising fitness."""

    name = "cmaes"

    def __init__(self, n_genes: int, population: int, seed: int, sigma0: float = 0.3,
                 bounds=(-1.0, 1.0), diagonal: bool | None = None,
                 x0: np.ndarray | None = None):
        n_genes, population, seed = int(n_genes), int(population), int(seed)
        if n_genes < 1:
            raise UserError(f"cmaes: n_genes must be >= 1, got {n_genes}")
        if population < 2:
            raise UserError(f"cmaes: population must be >= 2, got {population}")
        if not (math.isfinite(sigma0) and sigma0 > 0):
            raise UserError(f"cmaes: sigma0 must be a positive number, got {sigma0}")
        lo, hi = float(bounds[0]), float(bounds[1])
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise UserError(f"cmaes: bounds must be finite with lower < upper, got {bounds}")
        if x0 is None:
            x0 = np.full(n_genes, 0.5 * (lo + hi))
        x0 = np.array(x0, dtype=np.float64).reshape(-1)
        if x0.shape != (n_genes,):
            raise UserError(f"cmaes: x0 has {x0.size} values, expected n_genes={n_genes}")
        if np.any(x0 < lo) or np.any(x0 > hi) or not np.all(np.isfinite(x0)):
            raise UserError(f"cmaes: x0 must lie inside the bounds [{lo}, {hi}]")

        self.n_genes = n_genes
        self.population = population
        self.seed = seed
        self.sigma0 = float(sigma0)
        self.bounds = (lo, hi)
        self.diagonal = bool(n_genes > DIAGONAL_ABOVE) if diagonal is None else bool(diagonal)
        self.x0 = x0
        self.generation = 0
        self._best_genome: np.ndarray | None = None
        self._best_fitness = -math.inf
        self._pending: np.ndarray | None = None  # genotypes of the last ask(), not yet told
        self._pending_pheno: np.ndarray | None = None
        self._rng = _gen_from_seed(seed)
        self._bound = BoundTransform([lo, hi])
        self._es = self._new_es()

    # -- construction -------------------------------------------------------------------
    def _randn(self, *shape):
        return self._rng.standard_normal(shape)

    def _new_es(self) -> cma.CMAEvolutionStrategy:
        opts = {
            "popsize": self.population,
            "CMA_diagonal": self.diagonal,
            "CMA_mirrors": 0,        # mirrors would round stochastically with the global RNG
            "randn": self._randn,    # per-instance generator, never numpy's global RNG
            "seed": float("nan"),    # nan: pycma does not seed the global RNG
            "verbose": -9, "verb_disp": 0, "verb_log": 0, "verb_time": False,
            # termination is the run loop's business; keep pycma's criteria out of the way
            "maxiter": float("inf"), "maxfevals": float("inf"),
        }
        # the mean lives in genotype space: the inverse bound transform of x0
        x0_geno = np.asarray(self._bound.inverse(self.x0.copy()), dtype=np.float64)
        return cma.CMAEvolutionStrategy(x0_geno, self.sigma0, opts)

    # -- ask / tell ---------------------------------------------------------------------
    def _to_pheno(self, geno: np.ndarray) -> np.ndarray:
        lo, hi = self.bounds
        pheno = np.array([self._bound.repair(g, copy_if_changed=True) for g in geno],
                         dtype=np.float64)
        return np.clip(pheno, lo, hi)  # guard against a last-ulp overshoot

    def ask(self) -> np.ndarray:
        """Genomes to evaluate, (population, n_genes), inside the bounds. Asking again before
        tell() returns the same genomes."""
        if self._pending is None:
            geno = np.array(self._es.ask(), dtype=np.float64)
            self._pending = geno
            self._pending_pheno = self._to_pheno(geno)
        return self._pending_pheno.copy()

    def tell(self, fitness: np.ndarray) -> None:
        if self._pending is None:
            raise RuntimeError("cmaes: tell() without a preceding ask()")
        f = np.asarray(fitness, dtype=np.float64).reshape(-1)
        if f.shape != (self.population,):
            raise ValueError(f"cmaes: expected {self.population} fitness values, got {f.size}")
        if np.any(np.isnan(f)):
            raise ValueError("cmaes: fitness contains NaN")
        i = int(np.argmax(f))
        if self._best_genome is None or f[i] > self._best_fitness:
            self._best_fitness = float(f[i])
            self._best_genome = self._pending_pheno[i].copy()
        self._es.tell(list(self._pending), (-f).tolist())
        self._pending = None
        self._pending_pheno = None
        self.generation += 1

    @property
    def best_genome(self) -> np.ndarray:
        if self._best_genome is None:
            return self.x0.copy()
        return self._best_genome.copy()

    @property
    def best_fitness(self) -> float:
        return self._best_fitness

    @property
    def sigma(self) -> float:
        return float(self._es.sigma)

    @property
    def mean(self) -> np.ndarray:
        """Distribution mean, mapped into the bounds."""
        return self._to_pheno(np.asarray(self._es.mean, dtype=np.float64)[None, :])[0]

    # -- state --------------------------------------------------------------------------
    def state(self) -> dict:
        st: dict = {
            "format": STATE_FORMAT,
            "name": self.name,
            "cma_version": cma.__version__,
            "n_genes": self.n_genes,
            "population": self.population,
            "seed": self.seed,
            "sigma0": self.sigma0,
            "bounds": [self.bounds[0], self.bounds[1]],
            "diagonal": int(self.diagonal),
            "x0": self.x0.copy(),
            "generation": self.generation,
            "has_best": int(self._best_genome is not None),
            "best_genome": self.best_genome,
            "best_fitness": self._best_fitness,
            "has_pending": int(self._pending is not None),
            "pending_genotypes": (self._pending.copy() if self._pending is not None
                                  else np.zeros((0, self.n_genes))),
        }
        bg = self._rng.bit_generator.state
        st["rng_bit_generator"] = bg["bit_generator"]
        st["rng_state"] = format(bg["state"]["state"], "x")  # 128-bit ints as hex strings
        st["rng_inc"] = format(bg["state"]["inc"], "x")
        st["rng_has_uint32"] = int(bg["has_uint32"])
        st["rng_uinteger"] = int(bg["uinteger"])
        manifest: dict[str, str] = {}
        for key, value in _extract(self._es, manifest).items():
            st[key] = value
        st["pycma_manifest"] = json.dumps(manifest, sort_keys=True)
        return st

    @classmethod
    def from_state(cls, state: dict, config=None) -> "CMAES":
        """Rebuild from state(); values may be numpy arrays/0-d arrays (npz) or lists (JSON).
        ``config`` is accepted for the Optimizer protocol; everything comes from the state."""
        try:
            fmt = str(_scalar(state["format"]))
            if fmt != STATE_FORMAT:
                raise UserError(f"cmaes: checkpoint format {fmt!r}, expected {STATE_FORMAT!r}")
            version = str(_scalar(state["cma_version"]))
            if version != cma.__version__:
                raise UserError(f"cmaes: checkpoint written with cma {version}, installed is "
                                f"{cma.__version__}; an exact resume needs the same version")
            bounds = np.asarray(state["bounds"], dtype=np.float64).reshape(-1)
            opt = cls(int(_scalar(state["n_genes"])), int(_scalar(state["population"])),
                      int(_scalar(state["seed"])), sigma0=float(_scalar(state["sigma0"])),
                      bounds=(float(bounds[0]), float(bounds[1])),
                      diagonal=bool(_scalar(state["diagonal"])),
                      x0=np.asarray(state["x0"], dtype=np.float64))
            opt.generation = int(_scalar(state["generation"]))
            if int(_scalar(state["has_best"])):
                opt._best_genome = np.asarray(state["best_genome"], dtype=np.float64).reshape(-1)
                opt._best_fitness = float(_scalar(state["best_fitness"]))
            opt._rng.bit_generator.state = {
                "bit_generator": str(_scalar(state["rng_bit_generator"])),
                "state": {"state": int(str(_scalar(state["rng_state"])), 16),
                          "inc": int(str(_scalar(state["rng_inc"])), 16)},
                "has_uint32": int(_scalar(state["rng_has_uint32"])),
                "uinteger": int(_scalar(state["rng_uinteger"])),
            }
            manifest = json.loads(str(_scalar(state["pycma_manifest"])))
            _restore(opt._es, manifest, state)
            if int(_scalar(state["has_pending"])):
                geno = np.asarray(state["pending_genotypes"], dtype=np.float64)
                geno = geno.reshape(-1, opt.n_genes)
                for g in geno:  # as ask() does, so tell() finds the genotypes it sampled
                    opt._es.sent_solutions.insert(g, geno=g.copy(), iteration=opt._es.countiter)
                opt._pending = geno
                opt._pending_pheno = opt._to_pheno(geno)
        except KeyError as e:
            raise UserError(f"cmaes: checkpoint state lacks {e.args[0]!r}") from None
        return opt


# -- extraction / restoration of pycma internals ----------------------------------------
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
        b = bool(_scalar(value))
        return b if tag == "bool" else np.bool_(b)
    if tag == "int":
        return int(_scalar(value))
    if tag == "np.int64":
        return np.int64(_scalar(value))
    if tag == "float":
        return float(_scalar(value))
    if tag == "np.float64":
        return np.float64(_scalar(value))
    if tag == "str":
        return str(_scalar(value))
    if tag.startswith("ndarray:"):
        _, dtype, order, shape = tag.split(":", 3)
        arr = np.array(value, dtype=np.dtype(dtype)).reshape(json.loads(shape))
        return np.asfortranarray(arr) if order == "F" else np.ascontiguousarray(arr)
    if tag == "dict[json]":
        return json.loads(str(_scalar(value)))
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


def _extract(es, manifest: dict) -> dict:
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


def _restore(es, manifest: dict, state: dict) -> None:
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
