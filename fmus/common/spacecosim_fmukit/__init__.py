"""Façade helpers shared by the spacecosim FMUs (FMI side: may import pythonfmu; never physics).

``fast_getters`` (a class decorator) replaces pythonfmu 0.7's per-variable getters (a dict lookup, an
isinstance check and a lambda calling getattr for every value, about 0.4 µs each) by one
``operator.attrgetter`` per distinct list of value references, built on first use: reading the 40 outputs of
the tether FMU each step costs a tenth as much. It assumes what every façade here does: each variable is a
plain attribute of the slave named like the variable.
Values are converted as pythonfmu converts them (``float``, ``int``, ``bool``, ``str``), so that its C++ wrapper
always receives the type it expects. Bundled into every FMU from this one source (fmus/fmus.toml), so the copy
that a process imports first is the same code.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from operator import attrgetter
from typing import Any

from pythonfmu.variables import Boolean, Integer, Real, String

_CACHE = "_spacecosim_getters"


def _getter(kind: type, convert: Callable[[Any], Any]) -> Callable[[Any, Sequence[int]], list]:
    def get(self, vrs: Sequence[int]) -> list:
        key = (kind, *vrs)  # the getters of all types share the cache
        cache = self.__dict__.get(_CACHE)
        if cache is None:
            cache = self.__dict__[_CACHE] = {}
        entry = cache.get(key)
        if entry is None:
            names = []
            for vr in key[1:]:
                variable = self.vars[vr]
                if not isinstance(variable, kind):
                    raise TypeError(f"Variable with valueReference={vr} is not of type {kind.__name__}!")
                names.append(variable.local_name)
            entry = cache[key] = (attrgetter(*names), len(names) == 1)  # one name: attrgetter gives the value
        read, single = entry
        return [convert(read(self))] if single else list(map(convert, read(self)))

    get.__doc__ = f"pythonfmu's get_{kind.__name__.lower()}, with one attrgetter per list of value references."
    return get


get_real = _getter(Real, float)
get_integer = _getter(Integer, int)
get_boolean = _getter(Boolean, bool)
get_string = _getter(String, str)


def fast_getters(cls: type) -> type:
    """Class decorator for a façade: pythonfmu's four getters replaced by the ones above.

    A decorator and not a base class: pythonfmu's C++ side finds the slave class by the literal line
    ``class X(Fmi2Slave):`` in the FMU's script.
    """
    cls.get_real, cls.get_integer, cls.get_boolean, cls.get_string = get_real, get_integer, get_boolean, get_string
    return cls
