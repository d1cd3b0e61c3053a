"""Façade helpers shared by the spacecosim FMUs (FMI side: may import pythonfmu; never physics).

- :class:`Var` and :class:`Variables`: a façade declares its variables once, in one table (type, name, causality,
  variability, initial, start value, description, unit, and the model argument a parameter feeds);
  ``Variables.declare(slave)`` sets each start value as an attribute and registers the variable with pythonfmu,
  in table order (the value references). The unit goes to the end of the description in brackets, where
  orchestrator/build.py turns it into the FMI ``unit`` attribute.
- :class:`ParameterError` and ``Variables.model_parameters(slave)``: a model error that names one of its own
  arguments (an exception with ``parameter``, ``value`` and ``reason`` attributes) becomes an error naming the FMU
  parameter that fed it, with the value the FMU was given.
- ``full_fmu_state`` (a class decorator): the FMU state (fmi2Get/SetFMUstate, fmi2(De)SerializeFMUstate) is
  the whole slave, pickled: every variable's value and every attribute the façade adds, the model objects with
  everything they hold (integrator state, caches, event trackers, peaks). The model objects must pickle
  completely (spacecosim_tether's DOP853 holders do so through ``__getstate__``).
- ``fast_getters`` (a class decorator) replaces pythonfmu 0.7's per-variable getters (a dict lookup, an
  isinstance check and a lambda calling getattr for every value, about 0.4 µs each) by one
  ``operator.attrgetter`` per distinct list of value references, built on first use: reading the 40 outputs of
  the tether FMU each step costs a tenth as much. It assumes what every façade here does (``Variables.declare``
  makes it so): each variable is a plain attribute of the slave named like the variable. Values are converted as
  pythonfmu converts them (``float``, ``int``, ``bool``, ``str``), so that its C++ wrapper always receives the
  type it expects.
- :func:`bundled_file`: a data file of a bundled package as *this instance* has it, in the resource folder the
  host gave at instantiation. pythonfmu imports an FMU's modules by name into the host's one interpreter, so an
  FMU instantiated again (or its FMI 3.0 twin, or another FMU bundling the same package) runs the modules the
  first instance imported, whose ``__file__`` points into that instance's folder, which the host may have
  deleted since (fmpy's ``simulate_fmu`` does): a façade reads its data through this function, never through
  a module's ``__file__`` or ``importlib.resources``.
- :func:`host_packages` (``spacecosim_fmukit.host``): a façade imports its physics inside it, so that a package
  missing from the host's Python fails the instantiation with a message naming the package and the
  ``pythonfmu deploy`` command.

Bundled into every FMU from this one source (fmus/fmus.toml), so the copy that a process imports first is the
same code. No class here derives from ``Fmi2Slave``: pythonfmu's C++ side finds the slave class by the literal
line ``class X(Fmi2Slave):`` in the FMU's script, and its builder takes the deepest ``Fmi2Slave`` subclass there.
"""

from __future__ import annotations

import importlib.util
import pickle
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from operator import attrgetter
from pathlib import Path
from typing import Any

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, ScalarVariable, String

from .host import MissingPackageError, host_packages

__all__ = ["MissingPackageError", "ParameterError", "Var", "Variables", "bundled_file", "fast_getters",
           "full_fmu_state", "get_boolean", "get_integer", "get_real", "get_string", "host_packages"]


# -- declaration ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Var:
    """One FMU variable as its façade declares it.

    Attributes
    ----------
    kind : type
        pythonfmu's ``Real``, ``Integer``, ``Boolean`` or ``String``.
    name : str
        The FMI name, which is also the slave's attribute holding the value.
    causality, variability, initial : pythonfmu enums or None
        FMI attributes (None: not written).
    start : object
        The attribute's value when the slave is created (pythonfmu writes the value the attribute holds at the
        end of ``__init__`` as the FMI start value).
    description : str
        What the variable holds, without its unit.
    unit : str or None
        Its unit, e.g. ``"km/s"``, ``"1"`` for a ratio (Real variables).
    attribute : str or None
        For a parameter: the name under which the model's errors refer to the value it feeds, when that is
        not the parameter's own name (``ballistic_coefficient_kg_per_m2`` for ``rlv_ballistic_coefficient_kg_per_m2``).
    """

    kind: type[ScalarVariable]
    name: str
    causality: Fmi2Causality
    start: Any
    description: str
    unit: str | None = None
    variability: Fmi2Variability | None = None
    initial: Fmi2Initial | None = None
    attribute: str | None = None

    @classmethod
    def parameter(cls, kind: type[ScalarVariable], name: str, start: Any, description: str,
                  unit: str | None = None, *, tunable: bool = False, attribute: str | None = None) -> Var:
        """A parameter, ``fixed`` unless ``tunable``."""
        variability = Fmi2Variability.tunable if tunable else Fmi2Variability.fixed
        return cls(kind, name, Fmi2Causality.parameter, start, description, unit, variability, None, attribute)

    @classmethod
    def input(cls, kind: type[ScalarVariable], name: str, start: Any, description: str,
              unit: str | None = None) -> Var:
        """An input (continuous, no initial attribute)."""
        return cls(kind, name, Fmi2Causality.input, start, description, unit)

    @classmethod
    def output(cls, kind: type[ScalarVariable], name: str, start: Any, description: str,
               unit: str | None = None) -> Var:
        """An output with ``initial = exact``; ``discrete`` unless it is a Real."""
        variability = None if kind is Real else Fmi2Variability.discrete
        return cls(kind, name, Fmi2Causality.output, start, description, unit, variability, Fmi2Initial.exact)

    @property
    def fmi_description(self) -> str:
        """The description as the model description carries it: ``"<description> [<unit>]"``."""
        return f"{self.description} [{self.unit}]" if self.unit else self.description

    def scalar_variable(self) -> ScalarVariable:
        """The pythonfmu variable to register."""
        return self.kind(self.name, causality=self.causality, description=self.fmi_description,
                         variability=self.variability, initial=self.initial)


_PYTHON_TYPE: dict[type[ScalarVariable], type] = {Real: float, Integer: int, Boolean: bool, String: str}


class ParameterError(ValueError):
    """A parameter value that the model refuses, named as the FMU declares the parameter.

    Attributes ``parameter`` (the FMU name), ``value`` (the value the FMU was given) and ``reason``.
    """

    def __init__(self, parameter: str, value: object, reason: str) -> None:
        super().__init__(f"parameter {parameter} = {value!r}: {reason}")
        self.parameter = parameter
        self.value = value
        self.reason = reason


class Variables:
    """The variable table of one façade, in registration order (value reference = position)."""

    def __init__(self, *variables: Var) -> None:
        names = [v.name for v in variables]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"variables declared twice: {', '.join(repeated)}")
        self._variables = variables
        self._by_model_name = {v.attribute or v.name: v for v in variables if v.causality == Fmi2Causality.parameter}

    def __iter__(self) -> Iterator[Var]:
        return iter(self._variables)

    def __len__(self) -> int:
        return len(self._variables)

    def names(self, causality: Fmi2Causality | None = None) -> tuple[str, ...]:
        """The declared names (of one causality), in table order."""
        return tuple(v.name for v in self._variables if causality is None or v.causality == causality)

    def declare(self, slave: Fmi2Slave) -> None:
        """Set every start value as an attribute of ``slave`` (as the Python type of its FMI type) and register
        the variables, in table order."""
        for variable in self._variables:
            setattr(slave, variable.name, _PYTHON_TYPE[variable.kind](variable.start))
            slave.register_variable(variable.scalar_variable())

    def parameter_for(self, model_name: str) -> Var | None:
        """The parameter whose value the model knows as ``model_name`` (None if no parameter feeds it)."""
        return self._by_model_name.get(model_name)

    @contextmanager
    def model_parameters(self, slave: Fmi2Slave) -> Iterator[None]:
        """Raise a model's refusal of a value as a :class:`ParameterError` naming the FMU parameter.

        An exception raised inside the block that names the refused argument (``parameter``, with ``reason``)
        is re-raised as ``ParameterError(<FMU name>, <the slave's value>, reason)`` when a declared parameter
        feeds that argument; any other exception passes unchanged.
        """
        try:
            yield
        except ValueError as exc:
            declared = self.parameter_for(getattr(exc, "parameter", None))
            reason = getattr(exc, "reason", None)
            if declared is None or reason is None:
                raise
            raise ParameterError(declared.name, getattr(slave, declared.name), reason) from None


# -- resources -----------------------------------------------------------------------------------------------
def bundled_file(slave: Fmi2Slave, package: str, name: str) -> Path:
    """The data file ``name`` of the bundled package ``package``, in this instance's resource folder.

    The folder is the one the host gave this instance at instantiation (fmi2Instantiate's
    ``fmuResourceLocation``, fmi3InstantiateCoSimulation's ``resourcePath``; pythonfmu passes it to the slave as
    ``resources``): ``<resources>/<package>/<name>``, where the build bundles the package. A slave made without
    one (the façade used as a plain Python class) gets the file beside the installed package. Raises
    ``FileNotFoundError`` naming the file and the folder when it is not there.
    """
    folder = getattr(slave, "resources", None)
    if folder:
        path = Path(folder) / package / name
    else:
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            raise FileNotFoundError(f"{name}: package {package} is not installed and the FMU has no resource folder")
        path = Path(next(iter(spec.submodule_search_locations))) / name
    if not path.is_file():
        raise FileNotFoundError(f"{name} of {package} is not in {path.parent}: the FMU's resources are incomplete")
    return path


# -- FMU state ---------------------------------------------------------------------------------------------------
_CACHE = "_spacecosim_getters"


def _slave_basics() -> frozenset[str]:
    """The attributes pythonfmu's Fmi2Slave sets for itself (variable registry, log queue, identity)."""

    class _Probe(Fmi2Slave):
        def do_step(self, current_time: float, step_size: float) -> bool:
            return True

    return frozenset(vars(_Probe(instance_name="probe"))) | {_CACHE}


_NOT_STATE = _slave_basics()


def _get_fmu_state(self: Fmi2Slave) -> bytes:
    """The slave's complete state, pickled: (class name, every attribute but pythonfmu's own)."""
    values = {key: value for key, value in vars(self).items() if key not in _NOT_STATE}
    return pickle.dumps((type(self).__qualname__, values), protocol=pickle.HIGHEST_PROTOCOL)


def _set_fmu_state(self: Fmi2Slave, state: bytes) -> None:
    """Make ``state`` (from :func:`_get_fmu_state`, of this or another instance of the FMU) the slave's state.

    Unpickled afresh each time, so that one state can be set again and again; attributes the state does not have
    (made after it was taken) are removed.
    """
    owner, values = pickle.loads(state)
    if owner != type(self).__qualname__:
        raise ValueError(f"an FMU state of {owner}, not of {type(self).__qualname__}")
    for key in [key for key in vars(self) if key not in _NOT_STATE and key not in values]:
        delattr(self, key)
    vars(self).update(values)


def _state_to_bytes(state: bytes) -> bytes:
    return state


def _state_from_bytes(data: bytes) -> bytes:
    return bytes(data)


def full_fmu_state(cls: type) -> type:
    """Class decorator for a façade: fmi2GetFMUstate/SetFMUstate and (de)serialization of its complete state.

    The state is the bytes of a pickle (see :func:`_get_fmu_state`), so serializing it is the identity and a
    state deserialized in another process restores a fresh instance of the same FMU. Pickle runs code named by
    the bytes it reads: deserialize only states this FMU wrote.
    """
    cls._get_fmu_state = _get_fmu_state
    cls._set_fmu_state = _set_fmu_state
    cls._fmu_state_to_bytes = staticmethod(_state_to_bytes)
    cls._fmu_state_from_bytes = staticmethod(_state_from_bytes)
    return cls


# -- fast getters ----------------------------------------------------------------------------------------------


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
