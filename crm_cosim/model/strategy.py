"""Strategies: the interchangeable parts a model is built from, each with its own parameters.

A *family* is a direct subclass of [`Strategy`][crm_cosim.model.strategy.Strategy] with the method
its members implement: [`Decomposition`][crm_cosim.model.decomposition.Decomposition] (cluster
coefficients), [`Optimizer`][crm_cosim.model.regression.Optimizer] (the regression) and
[`Differentiation`][crm_cosim.model.differentiation.Differentiation] (time derivatives of the
training data).
A member that sets ``kind`` is registered under that name in its family: scenario files,
logs and model files name it so (``"knn"``, or the table ``{kind = "knn", n_neighbors = 5}``),
and a model's string argument (``decomposition="knn"``) is that member with its defaults.

A user-written member plugs in the same way::

    class Nearest(Decomposition):
        kind = "nearest"                     # optional: makes it a name and recordable

        def encode(self, Xn, Cn):            # one-hot weights of the nearest centroid
            ...

    ClusterRegressionModel(decomposition=Nearest())   # or decomposition="nearest"

Strategies are scikit-learn estimators (``BaseEstimator``): their parameters are their
``__init__`` arguments, so ``get_params``/``set_params`` (also nested, as
``decomposition__n_neighbors``), ``repr`` and ``sklearn.base.clone`` work on them and on the
models that hold them.  Two strategies are equal when they are of one class with equal
parameters.
"""

from __future__ import annotations

from abc import ABCMeta
from collections.abc import Mapping
from typing import Any, ClassVar, TypeVar

from sklearn.base import BaseEstimator

from crm_cosim.errors import ModelError

S = TypeVar("S", bound="Strategy")


class Strategy(BaseEstimator, metaclass=ABCMeta):
    """Base of the strategy families; see the module docstring.

    Class attributes:
        kind: the member's name in scenario files, logs and model files (a member without
            one is usable from Python but is recorded by its class path and cannot be read
            back from a record).
        label: the family's name in error messages (``"decomposition"``).
    """

    kind: ClassVar[str] = ""
    label: ClassVar[str] = "strategy"
    #: name -> member class; one dict per family (set by ``__init_subclass__``)
    _registry: ClassVar[dict[str, type[Strategy]]] = {}
    #: further names of a member with given parameters (``"central2"``), per family
    aliases: ClassVar[dict[str, dict[str, Any]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if Strategy in cls.__bases__:  # a family: its own registry
            cls._registry = {}
            cls.aliases = dict(cls.__dict__.get("aliases", {}))
            return
        kind = cls.__dict__.get("kind")
        if kind:
            known = cls._registry.get(kind)
            if known is not None and known.__qualname__ != cls.__qualname__:
                raise TypeError(f"{cls.label} kind {kind!r} is taken by {known.__name__}")
            cls._registry[kind] = cls

    # ------------------------------------------------------------------ checks
    def check(self) -> None:
        """Raise [`ModelError`][crm_cosim.errors.ModelError] for invalid parameters (the
        models call it before fitting); a member with parameters overrides it."""

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and \
            other.get_params(deep=False) == self.get_params(deep=False)

    __hash__ = None  # type: ignore[assignment]  # mutable (set_params): not hashable

    # ------------------------------------------------------------------ names and records
    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The family's names: its registered kinds, then its aliases."""
        return tuple(cls._registry) + tuple(a for a in cls.aliases if a not in cls._registry)

    @classmethod
    def registered_kind(cls) -> str | None:
        """The kind this very class is registered under (``None`` for a subclass that does
        not set its own)."""
        kind = cls.__dict__.get("kind")
        return kind if kind and cls._registry.get(kind) is cls else None

    def to_record(self) -> dict[str, Any]:
        """``{"kind": ..., **parameters}``: the table form of scenario files and logs
        (a member without its own kind is named ``module:class``)."""
        kind = self.registered_kind() or f"{type(self).__module__}:{type(self).__qualname__}"
        return {"kind": kind, **self.get_params(deep=False)}

    @classmethod
    def from_record(cls: type[S], table: Mapping[str, Any]) -> S:
        """The member a [`to_record`][crm_cosim.model.strategy.Strategy.to_record] table describes
        (unknown kinds and parameters are a ModelError)."""
        table = dict(table)
        kind = table.pop("kind", None)
        member = cls._registry.get(kind) if isinstance(kind, str) else None
        if member is None:
            raise ModelError(f"unknown {cls.label} kind {kind!r}: expected one of "
                             f"{', '.join(cls._registry)}")
        try:
            strategy = member(**table)
        except TypeError as error:
            raise ModelError(f"{cls.label} {kind!r}: {error}") from None
        return strategy

    @classmethod
    def from_name(cls: type[S], name: str) -> S:
        """The member a name stands for, with its default parameters (or an alias's)."""
        if name in cls._registry:
            return cls._registry[name]()
        if name in cls.aliases:
            return cls.from_record(cls.aliases[name])
        raise ModelError(f"{cls.label} must be one of {', '.join(cls.names())}, "
                         f"got {name!r}")

    @classmethod
    def resolve(cls: type[S], value: S | str | Mapping[str, Any]) -> S:
        """A member from what a model accepts: a member, a name or a table; checked."""
        if isinstance(value, cls):
            strategy = value
        elif isinstance(value, str):
            strategy = cls.from_name(value)
        elif isinstance(value, Mapping):
            strategy = cls.from_record(value)
        else:
            raise ModelError(f"{cls.label} must be a {cls.__name__}, one of the names "
                             f"{', '.join(cls.names())} or a table with a kind, got {value!r}")
        strategy.check()
        return strategy
