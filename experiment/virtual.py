"""The virtual operator of a condition: :class:`hoid.simulate.StepOperator` set up from
the condition's plant, display and operator description.

The protocol condition's operator table (:attr:`hoid.protocol.Condition.operator`) holds
the model parameters (names as in :mod:`hoid.models.operator`; the model's equalisation
is the plant kind) and the remnant's ``noise_ratio`` (default 0) and ``T_lr`` (default:
the plant's, 0.2 s SI / 12 s DI).

The remnant gain is set by the foundation from the expected noise ratio for the run's
forcing functions; each run gets its own seed (session seed and run index), so runs
scatter like a subject's.
"""

from __future__ import annotations

from typing import Any

from hoid.errors import ProtocolError

from experiment.plan import ConditionSpec

__all__ = ["make_operator", "OperatorFactory"]


class OperatorFactory:
    """``factory(condition, fs, seed)`` for :class:`experiment.inputs.VirtualInput` that
    computes each condition's remnant gain K_r once (it depends on the plant, model,
    parameters and forcing amplitudes, not on the seed) and reuses it for later runs."""

    def __init__(self) -> None:
        self._K_r: dict[tuple[str, float], float] = {}

    def __call__(self, condition: ConditionSpec, fs: float, seed: int):
        key = (condition.condition.id, float(fs))
        op, desc = make_operator(condition, fs, seed, K_r=self._K_r.get(key))
        self._K_r[key] = float(op.K_r)
        return op, desc


def make_operator(condition: ConditionSpec, fs: float, seed: int, realisation: int = 1,
                  K_r: float | None = None) -> tuple[Any, dict[str, Any]]:
    """A fresh :class:`~hoid.simulate.StepOperator` and its JSON description.

    ``K_r`` (remnant gain) skips its computation from the noise ratio when given.
    """
    from hoid.models.operator import PreviewModel
    from hoid.models.remnant import RemnantSpec
    from hoid.simulate import StepOperator

    c = condition.condition
    op = dict(c.operator)
    if not op:
        raise ProtocolError(f"condition {c.id!r} has no virtual-operator parameters "
                            "(operator table); the virtual input needs them")
    eq = c.plant.kind
    model = PreviewModel(eq, c.display)
    theta = {k: float(v) for k, v in c.model_params.items() if k in model.names}
    missing = [n for n in model.names if n not in theta]
    if missing:
        raise ProtocolError(f"condition {c.id!r}: virtual-operator parameters "
                            f"{missing} missing for the {model.label} model (needs {model.names})")
    remnant = RemnantSpec(float(op.get("noise_ratio", 0.0)),
                          None if op.get("T_lr") is None else float(op["T_lr"]))
    ft = condition.target(realisation)
    fd = condition.disturbance_input if c.disturbance else None
    so = StepOperator(c.plant, model, theta, fs=fs, remnant=remnant, forcing_t=ft,
                      forcing_d=fd, seed=int(seed), K_r=K_r)
    desc = {"model": {"class": "PreviewModel", "equalisation": eq, "display": c.display},
            "theta": theta, "remnant": {"noise_ratio": remnant.noise_ratio, "T_lr": remnant.T_lr},
            "K_r": float(so.K_r), "seed": int(seed)}
    return so, desc
