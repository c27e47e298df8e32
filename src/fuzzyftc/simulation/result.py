"""The result of one simulation: logs at every sample, tables, metrics and plots."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..metrics import metrics_dict
from ..references import reference_values

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from ..plants import Plant
    from ..scenarios.model import Scenario

#: Signals the loop logs for every controller: true state, measured state, the controller's
#: command ``u``, the applied (limited, then faulty) input ``u^f`` and the filtered command ``u_f``.
#: The controller's own signals (DAFFTTC: ``s``, ``eps_hat``, ``sigma``, ``theta_norm``) are in
#: :attr:`SimulationResult.signals` and read as attributes too (``result.eps_hat``).
LOG_FIELDS = ("x", "z", "u", "ua", "uf")


class _Metrics:
    """``metrics()`` of a run's result: both result types keep the loop's accumulators."""

    def metrics(self) -> dict:
        """The metrics of SPEC section 4 (see :mod:`fuzzyftc.metrics`), from every sample of the run."""
        r: Any = self
        outputs, inputs = r.accumulators
        return metrics_dict(
            r.scenario, r.plant, outputs, inputs, r.samples, r.diverged_at, r.final_states, r.outcome, r.failure
        )


@dataclass
class SimulationResult(_Metrics):
    """Logs of one closed-loop run at the samples ``t_k = k dt``.

    Attributes
    ----------
    t : (K,) array
        Sample times (s).
    x, z : (K, n) arrays
        True and measured state.
    yd : (K, q) array
        Reference outputs ``y_d(t)``.
    u, ua, uf : (K, q) arrays
        The controller's command (DAFFTTC: eq. 14), the applied input ``u^f`` (the command
        limited to ``[actuator] limit``, then faulty, Table 1) and the filtered command.
    signals : dict of (K, q) arrays
        The controller's own signals by name (DAFFTTC: sliding variable ``s`` and the adaptive
        states ``eps_hat``, ``sigma``, ``theta_norm``, eqs. 16-18); also read as attributes.
    disturbance : (K, q) array
        The process disturbance ``d_i`` applied over each sample period.
    diverged_at : float or None
        Time of divergence (a non-finite value or a state beyond ``sim.divergence_bound``).
    outcome : str
        ``"completed"``, ``"diverged"``, ``"cancelled"`` (:class:`~fuzzyftc.simulation.engine.RunControl`)
        or ``"plant_error"`` (the plant's function failed; ``failure`` says where).
    failure : str or None
        What went wrong, for a plant error.
    log_every : int
        1 for every sample; ``d`` for a trajectory decimated by ``d`` (metrics use every sample).
    """

    scenario: Scenario
    plant: Plant
    t: np.ndarray
    x: np.ndarray
    z: np.ndarray
    u: np.ndarray
    ua: np.ndarray
    uf: np.ndarray
    signals: dict[str, np.ndarray]
    yd: np.ndarray
    disturbance: np.ndarray
    reference_signals: np.ndarray
    diverged_at: float | None = None
    log_every: int = 1
    samples: int = 0
    accumulators: tuple[np.ndarray, np.ndarray] = field(default=(np.empty(0), np.empty(0)), repr=False)
    final_states: dict = field(default_factory=dict, repr=False)
    outcome: str = "completed"
    failure: str | None = None

    @classmethod
    def from_logs(
        cls,
        compiled,
        logs,
        n_valid: int,
        log_every: int,
        outputs,
        inputs,
        final_states=None,
        outcome: str = "completed",
        failure: str | None = None,
    ) -> SimulationResult:
        """The result of a run from the kernel's logs and accumulators (used by the engine)."""
        dt = compiled.scenario.sim.dt
        rows = (n_valid - 1) // log_every + 1 if n_valid else 0
        t = (np.arange(rows) * log_every) * dt  # t_k = k dt, as the kernel computes it
        data = {name: getattr(logs, name)[:rows] for name in LOG_FIELDS}
        signals = {name: logs.controller[:rows, j, :] for j, name in enumerate(compiled.controller.signals)}
        dist = compiled.disturbance
        kept = np.arange(rows) * log_every
        disturbance = dist[kept] if dist.shape[0] > 1 else np.repeat(dist, rows, axis=0)
        return cls(
            scenario=compiled.scenario,
            plant=compiled.plant,
            t=t,
            signals=signals,
            yd=reference_values(compiled.reference, t),
            disturbance=disturbance,
            reference_signals=compiled.reference,
            diverged_at=_diverged_at(compiled, n_valid, outcome),
            log_every=log_every,
            samples=n_valid,
            accumulators=(outputs, inputs),
            final_states=final_states or {},
            outcome=outcome,
            failure=failure,
            **data,
        )

    def __getattr__(self, name: str):
        # the controller's signals read as attributes (result.eps_hat); only called for names
        # that are not fields
        signals = self.__dict__.get("signals")
        if signals is not None and name in signals:
            return signals[name]
        raise AttributeError(
            f"{type(self).__name__!r} has no attribute {name!r}"
            + (f"; this controller's signals: {', '.join(signals)}" if signals else "")
        )

    @property
    def diverged(self) -> bool:
        """Whether the run diverged (a non-finite value or a state beyond ``sim.divergence_bound``)."""
        return self.diverged_at is not None

    @property
    def y(self) -> np.ndarray:
        """Outputs ``y_i = x_i1`` (true)."""
        return self.x[:, list(self.plant.offsets)]

    @property
    def error(self) -> np.ndarray:
        """Tracking errors ``e_i = y_di - y_i`` (5), from the true outputs."""
        return self.yd - self.y

    def reference(self, order: int = 0) -> np.ndarray:
        """``order``-th derivative of the references at the samples."""
        return reference_values(self.reference_signals, self.t, order)

    def to_pandas(self) -> pd.DataFrame:
        """One row per sample: ``t``, states, ``yd``, ``u``, ``ua``, ``uf``, ``e``, the controller's
        signals (``s1``, ``eps_hat1``, ... for DAFFTTC), ``d``; measured states if they differ."""
        import pandas as pd

        return pd.DataFrame(self.columns())

    def columns(self) -> dict[str, np.ndarray]:
        """The columns of :meth:`to_pandas`, in its order: name to a ``(samples,)`` array."""
        columns: dict[str, Any] = {"t": self.t}
        for j, name in enumerate(self.plant.state_names):
            columns[name] = self.x[:, j]
        q = self.plant.q
        blocks = [
            ("yd", self.yd),
            ("u", self.u),
            ("ua", self.ua),
            ("uf", self.uf),
            ("e", self.error),
            *self.signals.items(),
            ("d", self.disturbance),
        ]
        for prefix, arr in blocks:
            for i in range(q):
                columns[f"{prefix}{i + 1}"] = arr[:, i]
        if self.scenario.sensor_faults or np.any(np.asarray(self.scenario.measurement_noise.variance) > 0):
            for j, name in enumerate(self.plant.state_names):
                columns[f"{name}_measured"] = self.z[:, j]
        return columns

    def plot(self, path=None, **kwargs):
        """The eight panels of the paper's Figs. 3-5 (see :func:`fuzzyftc.plotting.plot_result`)."""
        from ..plotting import plot_result

        return plot_result(self, path=path, **kwargs)


def _diverged_at(compiled, n_valid: int, outcome: str) -> float | None:
    return float(n_valid * compiled.scenario.sim.dt) if outcome == "diverged" else None


@dataclass
class RunSummary(_Metrics):
    """What a metrics-only run keeps: the scenario, its metrics and whether it diverged."""

    scenario: Scenario
    plant: Plant
    diverged_at: float | None
    samples: int
    accumulators: tuple[np.ndarray, np.ndarray] = field(repr=False, default=(np.empty(0), np.empty(0)))
    final_states: dict = field(repr=False, default_factory=dict)
    outcome: str = "completed"
    failure: str | None = None

    @classmethod
    def from_accumulators(
        cls,
        compiled,
        n_valid: int,
        outputs,
        inputs,
        final_states=None,
        outcome: str = "completed",
        failure: str | None = None,
    ) -> RunSummary:
        """The summary of a metrics-only run from the kernel's accumulators (used by the engine)."""
        return cls(
            compiled.scenario,
            compiled.plant,
            _diverged_at(compiled, n_valid, outcome),
            n_valid,
            (outputs, inputs),
            final_states or {},
            outcome,
            failure,
        )

    @property
    def diverged(self) -> bool:
        """Whether the run diverged (a non-finite value or a state beyond ``sim.divergence_bound``)."""
        return self.diverged_at is not None


def metrics_row(result) -> dict:
    """A run's row of :func:`metrics_frame` as a dict: the scenario name, ``outcome``, ``bounded``,
    ``diverged_at``, ``failure`` and every metric as ``<output or input>.<metric>``."""
    m = result.metrics()
    row = {
        "scenario": m["scenario"],
        "outcome": m["outcome"],
        "bounded": m["bounded"],
        "diverged_at": m["diverged_at"],
        "failure": m["failure"],
    }
    for group in ("outputs", "inputs"):
        for name, values in m[group].items():
            row.update({f"{name}.{key}": value for key, value in values.items()})
    return row


def metrics_frame(results) -> pd.DataFrame:
    """One row per run: the scenario name, ``outcome``, ``bounded``, ``diverged_at``, ``failure`` and
    every metric as ``<output or input>.<metric>`` (e.g. ``y1.rmse``, ``u2.chattering``)."""
    import pandas as pd

    return pd.DataFrame([metrics_row(result) for result in results])
