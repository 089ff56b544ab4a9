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

from animata.config import Config
from animata.errors import UserError
from animata.evolve import pycma_state
from animata.evolve.pycma_state import scalar

STATE_FORMAT = "animata.cmaes/1"
DIAGONAL_ABOVE = 200  # automatic separable CMA for more genes than this

def _gen_from_seed(seed: int) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(seed))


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

    @classmethod
    def from_config(cls, cfg: Config, n_genes: int, neuron_slices: np.ndarray,
                    init: np.ndarray | None = None) -> "CMAES":
        """The run's CMA-ES (the registry's constructor shape; the neuron slices are the GA's);
        init: the mean to start from (run.init_from), else the centre of the bounds."""
        diag = {"auto": None, "true": True, "false": False}[cfg.cmaes.diagonal]
        return cls(n_genes, cfg.ga.population, cfg.run.seed, sigma0=cfg.cmaes.sigma0, diagonal=diag, x0=init)

    @staticmethod
    def memory_bytes(n_genes: int, cfg: Config) -> int:
        """What it keeps beyond the population: the full covariance, its eigenvectors and a
        temporary (none for separable CMA, whose matrices are diagonal)."""
        if cfg.cmaes.diagonal == "false" or (cfg.cmaes.diagonal == "auto" and n_genes <= DIAGONAL_ABOVE):
            return 3 * n_genes ** 2 * 8
        return 0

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
        for key, value in pycma_state.extract(self._es, manifest).items():
            st[key] = value
        st["pycma_manifest"] = json.dumps(manifest, sort_keys=True)
        return st

    @classmethod
    def from_state(cls, state: dict, cfg: Config | None = None) -> "CMAES":
        """Rebuild from state(); values may be numpy arrays/0-d arrays (npz) or lists (JSON).
        ``cfg`` is accepted for the Optimizer protocol; everything comes from the state."""
        try:
            fmt = str(scalar(state["format"]))
            if fmt != STATE_FORMAT:
                raise UserError(f"cmaes: checkpoint format {fmt!r}, expected {STATE_FORMAT!r}")
            version = str(scalar(state["cma_version"]))
            if version != cma.__version__:
                raise UserError(f"cmaes: checkpoint written with cma {version}, installed is "
                                f"{cma.__version__}; an exact resume needs the same version")
            bounds = np.asarray(state["bounds"], dtype=np.float64).reshape(-1)
            opt = cls(int(scalar(state["n_genes"])), int(scalar(state["population"])),
                      int(scalar(state["seed"])), sigma0=float(scalar(state["sigma0"])),
                      bounds=(float(bounds[0]), float(bounds[1])),
                      diagonal=bool(scalar(state["diagonal"])),
                      x0=np.asarray(state["x0"], dtype=np.float64))
            opt.generation = int(scalar(state["generation"]))
            if int(scalar(state["has_best"])):
                opt._best_genome = np.asarray(state["best_genome"], dtype=np.float64).reshape(-1)
                opt._best_fitness = float(scalar(state["best_fitness"]))
            opt._rng.bit_generator.state = {
                "bit_generator": str(scalar(state["rng_bit_generator"])),
                "state": {"state": int(str(scalar(state["rng_state"])), 16),
                          "inc": int(str(scalar(state["rng_inc"])), 16)},
                "has_uint32": int(scalar(state["rng_has_uint32"])),
                "uinteger": int(scalar(state["rng_uinteger"])),
            }
            manifest = json.loads(str(scalar(state["pycma_manifest"])))
            pycma_state.restore(opt._es, manifest, state)
            if int(scalar(state["has_pending"])):
                geno = np.asarray(state["pending_genotypes"], dtype=np.float64)
                geno = geno.reshape(-1, opt.n_genes)
                for g in geno:  # as ask() does, so tell() finds the genotypes it sampled
                    opt._es.sent_solutions.insert(g, geno=g.copy(), iteration=opt._es.countiter)
                opt._pending = geno
                opt._pending_pheno = opt._to_pheno(geno)
        except KeyError as e:
            raise UserError(f"cmaes: checkpoint state lacks {e.args[0]!r}") from None
        return opt
