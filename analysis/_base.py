"""A computation object in the freud manner: parameters in the constructor, ``compute(...)``
returns ``self``, results are read-only attributes that raise a clear error before
``compute`` has run."""
from __future__ import annotations


class NotComputedError(AttributeError):
    """A result was read before ``compute`` ran."""


class Compute:
    """Base of the computation objects of :mod:`analysis`."""

    _computed = False

    def _require(self, name: str):
        if not self._computed:
            raise NotComputedError(f"{type(self).__name__}.{name} is not available: call compute(bed) first")
        return getattr(self, "_" + name)


def result(name: str, doc: str = ""):
    """A read-only property returning ``self._<name>`` once computed."""
    def get(self):
        return self._require(name)

    return property(get, doc=doc)
