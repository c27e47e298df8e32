"""The search algorithms behind ``fuzzyftc tune``: Optuna's samplers and nevergrad's particle swarm.

- ``tpe``: Optuna's tree-structured Parzen estimator (multivariate, with the constant liar so that
  the candidates of one batch differ), one or more objectives;
- ``cmaes``: Optuna's CMA-ES (one objective; a choice parameter is sampled independently);
- ``nsga2``: Optuna's NSGA-II, for Pareto fronts of two or more objectives;
- ``random``: uniform sampling, the baseline every method should beat;
- ``pso``: nevergrad's particle swarm optimisation (``ng.optimizers.PSO``, or ``ConfPSO`` with a
  population), the method the paper names for tuning. Nevergrad proposes; each proposal becomes
  an Optuna trial (its parameters fixed by ``enqueue_trial``), so every method shares the one
  Optuna storage, its trial numbers and its tables. The swarm lives in memory; a resumed run
  builds a fresh swarm from the same seed and tells it every completed trial of the storage
  (nevergrad's tell-not-asked: the best of them become its particles).

PSO works in the unit cube: each parameter's value is :meth:`Parameter.from_unit` of a coordinate
in [0, 1] (logarithmic for ``log`` parameters, an interval per value for a choice).
"""

from __future__ import annotations

import warnings

import numpy as np

from .spec import Parameter


def optuna_distributions(parameters: list[Parameter]) -> dict:
    """Optuna's distribution for each parameter, by key."""
    from optuna.distributions import BaseDistribution, CategoricalDistribution, FloatDistribution, IntDistribution

    out: dict[str, BaseDistribution] = {}
    for p in parameters:
        if p.type == "choice":
            out[p.key] = CategoricalDistribution(list(p.choices()))
        elif p.type == "int":
            low, high = p.bounds()
            out[p.key] = IntDistribution(int(low), int(high), log=p.log)
        else:
            low, high = p.bounds()
            out[p.key] = FloatDistribution(low, high, log=p.log)
    return out


def make_sampler(name: str, seed: int, population: int | None):
    """The Optuna sampler of ``name`` (for ``pso``: a random sampler that every trial bypasses)."""
    import optuna
    from optuna.exceptions import ExperimentalWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExperimentalWarning)
        if name == "tpe":
            return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)
        if name == "cmaes":
            return optuna.samplers.CmaEsSampler(
                seed=seed,
                popsize=population,
                warn_independent_sampling=False,
                independent_sampler=optuna.samplers.RandomSampler(seed=seed),
            )
        if name == "nsga2":
            return optuna.samplers.NSGAIISampler(seed=seed, population_size=population or 50)
        return optuna.samplers.RandomSampler(seed=seed)


class Swarm:
    """Nevergrad's particle swarm over the unit cube of ``parameters``, proposing one candidate at
    a time; ``batch`` candidates are in flight at once (nevergrad's ``num_workers``)."""

    def __init__(
        self, parameters: list[Parameter], seed: int, batch: int, population: int | None, maximize: bool = False
    ):
        import nevergrad as ng

        self.parameters = parameters
        self.sign = -1.0 if maximize else 1.0  # nevergrad minimises
        space = ng.p.Array(shape=(len(parameters),), lower=0.0, upper=1.0)
        space.random_state = np.random.RandomState(seed)
        family = ng.optimizers.ConfPSO(popsize=population) if population else ng.optimizers.PSO
        self.optimizer = family(parametrization=space, budget=None, num_workers=batch)
        self.pending: dict[int, object] = {}  # trial number -> nevergrad candidate

    def params(self, unit: np.ndarray) -> dict:
        return {p.key: p.from_unit(u) for p, u in zip(self.parameters, unit)}

    def propose(self) -> tuple[object, dict]:
        """A candidate and its parameter values."""
        candidate = self.optimizer.ask()
        return candidate, self.params(candidate.value)

    def asked(self, number: int, candidate) -> None:
        self.pending[number] = candidate

    def tell(self, number: int, value: float) -> None:
        self.optimizer.tell(self.pending.pop(number), self.sign * float(value))

    def restore(self, trials) -> int:
        """Tell the swarm the completed trials of a stored run (tell-not-asked); returns how many."""
        told = 0
        for trial in trials:
            unit = np.array([min(max(p.to_unit(trial.params[p.key]), 0.0), 1.0) for p in self.parameters])
            child = self.optimizer.parametrization.spawn_child(new_value=unit)
            self.optimizer.tell(child, self.sign * float(trial.values[0]))
            told += 1
        return told
