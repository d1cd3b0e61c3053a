"""Master algorithms: fixed-step Jacobi and Gauss–Seidel with per-slave step multiples (multi-rate).

An algorithm owns the stepping of the slaves and the transfer of connected values; it knows nothing of names
once built: connections are resolved into ``Port`` arrays and index pairs at construction, and a macro step is
array copies and FMI calls only.

At macro step k (time t_k = t0 + k·dt) a slave with step multiple m is *due* when k is a multiple of m; it then
steps from t_k by m·dt. Between its steps its outputs hold the values of its last step's end.

- **Jacobi**: every due slave gets its inputs from the outputs as they were at t_k, then all step. Order-free;
  first-order accurate for coupled systems with zero-order-hold inputs.
- **Gauss–Seidel**: due slaves step one after another in an order from the connection graph (a slave after the
  slaves it reads from); each reads the outputs its predecessors have just produced at t_{k+1}. Within a cycle
  (strongly connected component) the slaves step in scenario order, the first reading the others' previous
  values. Also first order, with a smaller error constant for one-way chains (exact transfer there).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from .scenario import Connection
from .slave import Port, Slave

MAX_SCHEDULE = 100_000


class SlaveLinks:
    """One slave's ports: connected outputs it publishes and the inputs it receives (with their sources)."""

    __slots__ = ("slave", "multiple", "step_s", "outputs", "inputs", "transfers")

    def __init__(self, slave: Slave, outputs: Sequence[Port], inputs: Sequence[Port],
                 transfers: Sequence[tuple[object, int, object, int]]):
        self.slave = slave
        self.multiple = slave.step_multiple
        self.step_s = 0.0  # m·dt, set by the algorithm from the integer-nanosecond step
        self.outputs = list(outputs)
        self.inputs = list(inputs)
        self.transfers = list(transfers)  # (source values, index, target values, index)

    def pull_inputs(self) -> None:
        for source, i, target, j in self.transfers:
            target[j] = source[i]
        for port in self.inputs:
            self.slave.set(port)

    def publish_outputs(self) -> None:
        for port in self.outputs:
            self.slave.get(port)


def link_slaves(slaves: Mapping[str, object], connections: Sequence[Connection],
                port_of, extra_outputs: Mapping[str, Sequence[str]] | None = None) -> dict[str, SlaveLinks]:
    """Resolve connections into ports and index pairs, once.

    ``port_of(slave, names)`` returns a ``{kind: Port}`` for the named variables of a slave;
    ``extra_outputs`` names outputs that must be read after every step though unconnected (``stop_when``).
    """
    published: dict[str, list[str]] = {name: [] for name in slaves}
    received: dict[str, list[str]] = {name: [] for name in slaves}
    for c in connections:
        if c.source.variable not in published[c.source.fmu]:
            published[c.source.fmu].append(c.source.variable)
        received[c.target.fmu].append(c.target.variable)
    for name, outputs in (extra_outputs or {}).items():
        for output in outputs:  # each output once, whichever lists name it (stop_when may also be recorded)
            if output not in published[name]:
                published[name].append(output)
    out_ports = {name: port_of(slaves[name], published[name]) for name in slaves}
    in_ports = {name: port_of(slaves[name], received[name]) for name in slaves}

    def locate(ports: Mapping[str, Port], variable: str) -> tuple[object, int]:
        for port in ports.values():
            if variable in port.names:
                return port.values, port.names.index(variable)
        raise KeyError(variable)

    links = {}
    for name, slave in slaves.items():
        transfers = []
        for c in connections:
            if c.target.fmu == name:
                transfers.append((*locate(out_ports[c.source.fmu], c.source.variable),
                                  *locate(in_ports[name], c.target.variable)))
        links[name] = SlaveLinks(slave, list(out_ports[name].values()), list(in_ports[name].values()), transfers)
    return links


class Algorithm:
    """Base of the fixed-step algorithms: ``initialize`` once, then ``step(k, t_s)`` per macro step."""

    def __init__(self, links: Mapping[str, SlaveLinks], order: Sequence[str], step_ns: int):
        self.links = [links[name] for name in order]
        for link in self.links:
            link.step_s = link.multiple * step_ns / 1e9
        # The slaves due at step k depend on k mod lcm(step multiples): precompute them, in order.
        self.period = math.lcm(*(link.multiple for link in self.links)) if self.links else 1
        if self.period > MAX_SCHEDULE:
            raise ValueError(f"step multiples {[link.multiple for link in self.links]} have a common period of "
                             f"{self.period} steps; keep it at most {MAX_SCHEDULE}")
        self.schedule = [tuple(link for link in self.links if k % link.multiple == 0) for k in range(self.period)]

    def initialize(self) -> None:
        """Publish the outputs at t0 and hand them to the connected inputs (what the first step starts from)."""
        for link in self.links:
            link.publish_outputs()
        for link in self.links:
            link.pull_inputs()

    def step(self, k: int, t_s: float) -> bool:  # pragma: no cover - abstract
        """Advance macro step k from t_k = ``t_s``; False when a slave ended the run by itself."""
        raise NotImplementedError


class Jacobi(Algorithm):
    def step(self, k: int, t_s: float) -> bool:
        due = self.schedule[k % self.period]
        for link in due:
            link.pull_inputs()
        alive = True
        for link in due:
            alive &= link.slave.do_step(t_s, link.step_s)
        for link in due:
            link.publish_outputs()
        return alive


class GaussSeidel(Algorithm):
    def step(self, k: int, t_s: float) -> bool:
        alive = True
        for link in self.schedule[k % self.period]:
            link.pull_inputs()
            alive &= link.slave.do_step(t_s, link.step_s)
            link.publish_outputs()
        return alive


def gauss_seidel_order(names: Sequence[str], connections: Sequence[Connection]) -> list[str]:
    """Slaves ordered so that each comes after those it reads from; cycles keep the scenario order.

    The strongly connected components (Tarjan) of the "source → reader" graph are ordered topologically
    (Kahn), taking among the ready components the one declared first; inside a component, scenario order.
    """
    position = {name: i for i, name in enumerate(names)}
    readers: dict[str, set[str]] = {name: set() for name in names}
    for c in connections:
        if c.source.fmu != c.target.fmu:
            readers[c.source.fmu].add(c.target.fmu)
    component_of = _strongly_connected(names, readers, position)
    members: dict[int, list[str]] = {}
    for name in names:
        members.setdefault(component_of[name], []).append(name)
    downstream: dict[int, set[int]] = {c: set() for c in members}
    for source, targets in readers.items():
        for target in targets:
            if component_of[source] != component_of[target]:
                downstream[component_of[source]].add(component_of[target])
    indegree = {c: 0 for c in members}
    for targets in downstream.values():
        for target in targets:
            indegree[target] += 1
    ready = [c for c in members if indegree[c] == 0]
    order: list[str] = []
    while ready:
        ready.sort(key=lambda c: position[members[c][0]])
        component = ready.pop(0)
        order += members[component]
        for target in downstream[component]:
            indegree[target] -= 1
            if indegree[target] == 0:
                ready.append(target)
    return order


def _strongly_connected(names: Sequence[str], edges: Mapping[str, set[str]],
                        position: Mapping[str, int]) -> dict[str, int]:
    """Tarjan's algorithm: the component number of every node."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    component_of: dict[str, int] = {}

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges[v], key=position.get):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            number = len(set(component_of.values()))
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component_of[w] = number
                if w == v:
                    break

    for name in names:
        if name not in index:
            visit(name)
    return component_of


ALGORITHMS = {"jacobi": Jacobi, "gauss-seidel": GaussSeidel}


def make_algorithm(kind: str, links: Mapping[str, SlaveLinks], names: Sequence[str],
                   connections: Sequence[Connection], step_ns: int) -> Algorithm:
    order = gauss_seidel_order(names, connections) if kind == "gauss-seidel" else list(names)
    return ALGORITHMS[kind](links, order, step_ns)
