"""Registry of identification methods by exact name, each with what it needs and takes.

A method family registers each of its methods with :func:`register`, declaring which
data the method needs (a disturbance or not), which keyword options it accepts, and the
cheapest options that still run it (a warm-up or smoke run).  Callers ask the
:class:`Method` instead of testing method names: ``m.accepts("seed")``,
``m.not_applicable(data)``.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Callable, Literal, Mapping

from hoid.errors import ParameterError

__all__ = ["Method", "register", "get_method", "available_methods", "FAMILY_MODULES"]

# Modules that register method families on import.
FAMILY_MODULES: tuple[str, ...] = ("hoid.nm.methods", "hoid.ssid.method")

Family = Literal["nelder-mead", "ssid"]


@dataclass(frozen=True)
class Method:
    """One registered identification method.

    Attributes
    ----------
    name : str
        Exact registered name, e.g. ``"U2_td"``.
    family : {"nelder-mead", "ssid"}
        The family: multi-start Nelder–Mead fits of a cost (Paper II Sec. III) or the
        subsystem identification with a candidate-pool search (Paper I Sec. III).
    fit : callable
        ``fit(data, **options) -> IdentificationResult``.
    needs_disturbance : bool
        Whether the method needs data with a disturbance (target + disturbance runs).
    data_used : str
        The describing functions or coefficients the cost uses, in words.
    options : tuple of str
        Keyword options ``fit`` accepts.
    quick_options : mapping
        The cheapest options that still run the method end to end (JIT warm-up, smoke).
    plant_kinds : tuple of str, optional
        The plant kinds the method can fit (None: any plant for which an operator model
        is given).
    """

    name: str
    family: Family
    fit: Callable[..., Any] = field(repr=False)
    needs_disturbance: bool
    data_used: str
    options: tuple[str, ...]
    quick_options: Mapping[str, Any] = field(default_factory=dict)
    plant_kinds: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "quick_options", MappingProxyType(dict(self.quick_options)))
        bad = set(self.quick_options) - set(self.options)
        if bad:
            raise RuntimeError(f"method {self.name!r}: quick options {sorted(bad)} are not options")

    @property
    def __name__(self) -> str:  # the fit function's name, as for a plain function
        return self.fit.__name__

    @property
    def data_kind(self) -> Literal["t", "td"]:
        """``"td"`` for a method that needs a disturbance, ``"t"`` otherwise."""
        return "td" if self.needs_disturbance else "t"

    def accepts(self, option: str) -> bool:
        """Whether ``option`` is one of the method's keyword options."""
        return option in self.options

    def not_applicable(self, data) -> str | None:
        """Why the method cannot run on ``data`` (a FrequencyData), or None if it can."""
        if self.needs_disturbance and not getattr(data, "has_disturbance", False):
            return f"{self.name} needs a disturbance (uses {self.data_used}); the data has none"
        kind = getattr(getattr(data, "plant", None), "kind", None)
        if self.plant_kinds is not None and kind not in self.plant_kinds:
            return (f"{self.name} fits only plants of kind {', '.join(self.plant_kinds)}; "
                    f"the data's plant is {kind!r}")
        return None

    def __call__(self, data, **options: Any):
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            raise ParameterError(f"{self.name}: unknown option(s) {', '.join(unknown)}; "
                                 f"valid: {', '.join(self.options)}")
        return self.fit(data, **options)


_REGISTRY: dict[str, Method] = {}


def keyword_options(fn: Callable, *, skip: tuple[str, ...] = ()) -> tuple[str, ...]:
    """Names of the keyword parameters of ``fn`` (its options), except ``skip``."""
    kinds = (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    params = list(inspect.signature(fn).parameters.values())[1:]  # the first is the data
    return tuple(p.name for p in params if p.kind in kinds and p.name not in skip)


def register(name: str, *, family: Family, needs_disturbance: bool, data_used: str,
             options: tuple[str, ...] | None = None,
             quick_options: Mapping[str, Any] | None = None,
             plant_kinds: tuple[str, ...] | None = None) -> Callable[[Callable], Callable]:
    """Decorator registering ``fn(data, **options) -> IdentificationResult`` as ``name``.

    ``options`` defaults to the keyword parameters of ``fn``.
    """

    def deco(fn: Callable) -> Callable:
        old = _REGISTRY.get(name)
        if old is not None and old.fit is not fn:
            raise RuntimeError(f"identification method {name!r} registered twice")
        _REGISTRY[name] = Method(name, family, fn, bool(needs_disturbance), data_used,
                                 tuple(options) if options is not None else keyword_options(fn),
                                 dict(quick_options or {}),
                                 tuple(plant_kinds) if plant_kinds is not None else None)
        return fn

    return deco


def _load_families() -> None:
    for mod in FAMILY_MODULES:
        importlib.import_module(mod)


def available_methods() -> tuple[str, ...]:
    """Names of all registered methods: family by family in the order of
    :data:`FAMILY_MODULES`, each family's in its registration order (the same whichever
    module was imported first)."""
    _load_families()
    order = {"nelder-mead": 0, "ssid": 1}
    return tuple(sorted(_REGISTRY, key=lambda n: order.get(_REGISTRY[n].family, len(order))))


def get_method(name: str) -> Method:
    """The method registered under exactly ``name``.

    Raises
    ------
    ParameterError
        Unknown name; the message lists the valid ones.
    """
    _load_families()
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ParameterError(
            f"unknown identification method {name!r}; valid methods: {', '.join(available_methods()) or '(none)'}"
        ) from None
