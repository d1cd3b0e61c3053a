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

from collections.abc import Mapping, Sequence
from typing import Any, TypedDict

from .model import Connection, schedule_period
from .slaves import Port, Slave


class SlaveLinks:
    """One slave's ports: connected outputs it publishes and the inputs it receives (with their sources)."""

    __slots__ = ("slave", "multiple", "step_s", "outputs", "inputs", "transfers", "scaled", "writes", "reads")

    def __init__(self, slave: Slave, outputs: Sequence[Port], inputs: Sequence[Port],
                 transfers: Sequence[tuple[object, int, object, int]],
                 scaled: Sequence[tuple[object, int, object, int, float, float]] = ()):
        self.slave = slave
        self.multiple = slave.step_multiple
        self.step_s = 0.0  # m·dt, set by the algorithm from the integer-nanosecond step
        self.outputs = list(outputs)
        self.inputs = list(inputs)
        self.transfers = list(transfers)  # (source values, index, target values, index)
        self.scaled = list(scaled)  # (source values, index, target values, index, factor, offset): converted
        # (call, port): the slave's set/get of each port (Slave.port_call: an FMU's own C function in this process)
        self.writes = tuple((slave.port_call(port, True), port) for port in self.inputs)
        self.reads = tuple((slave.port_call(port, False), port) for port in self.outputs)

    def pull_inputs(self) -> None:
        for source, i, target, j in self.transfers:
            target[j] = source[i]
        for source, i, target, j, factor, offset in self.scaled:
            target[j] = source[i] * factor + offset
        for write, port in self.writes:
            status = write()
            if status is not None and status > 1:
                self.slave.port_failed(port, status, True)

    def publish_outputs(self) -> None:
        for read, port in self.reads:
            status = read()
            if status is not None and status > 1:
                self.slave.port_failed(port, status, False)


def link_slaves(slaves: Mapping[str, Slave], connections: Sequence[Connection],
                extra_outputs: Mapping[str, Sequence[str]] | None = None) -> dict[str, SlaveLinks]:
    """Resolve connections into ports and index pairs, once.

    ``extra_outputs`` names outputs that must be read after every step though unconnected (``stop_when``, the
    recorded outputs). Each output is in one port once, whichever lists name it.
    """
    published: dict[str, list[str]] = {name: [] for name in slaves}
    received: dict[str, list[str]] = {name: [] for name in slaves}
    for c in connections:
        if c.source.variable not in published[c.source.fmu]:
            published[c.source.fmu].append(c.source.variable)
        received[c.target.fmu].append(c.target.variable)
    for name, outputs in (extra_outputs or {}).items():
        for output in outputs:
            if output not in published[name]:
                published[name].append(output)
    out_ports = {name: slaves[name].port(published[name], every_step=True) for name in slaves}
    in_ports = {name: slaves[name].port(received[name]) for name in slaves}

    def locate(ports: Mapping[str, Port], variable: str) -> tuple[object, int]:
        for port in ports.values():
            if variable in port.names:
                return port.values, port.names.index(variable)
        raise KeyError(variable)

    links = {}
    for name, slave in slaves.items():
        transfers, scaled = [], []
        for c in connections:
            if c.target.fmu == name:
                pair = (*locate(out_ports[c.source.fmu], c.source.variable), *locate(in_ports[name], c.target.variable))
                if c.transformed:
                    scaled.append((*pair, c.factor, c.offset))
                else:
                    transfers.append(pair)
        links[name] = SlaveLinks(slave, list(out_ports[name].values()), list(in_ports[name].values()), transfers,
                                 scaled)
    return links


class AlgorithmState(TypedDict):
    """What an algorithm holds between steps (a checkpoint's ``ports``): its value arrays, outputs then inputs of
    each slave in its order, as plain lists."""

    ports: list[list[Any]]


class Algorithm:
    """Base of the fixed-step algorithms: ``initialize`` once, then ``step(k, t_s)`` per macro step.

    Like every role (manipulators, observers, the step controller) it exports and imports its own state
    (libcosim's ``export_current_state``/``import_state``): ``export_state``, ``import_state``."""

    def __init__(self, links: Mapping[str, SlaveLinks], order: Sequence[str], step_ns: int):
        self.links = [links[name] for name in order]
        self.ports = [port for link in self.links for port in (*link.outputs, *link.inputs)]
        for link in self.links:
            link.step_s = link.multiple * step_ns / 1e9
        # The slaves due at step k depend on k mod lcm(step multiples): precompute them, in order.
        self.period = schedule_period([link.multiple for link in self.links])
        self.schedule = [tuple(link for link in self.links if k % link.multiple == 0) for k in range(self.period)]

    def initialize(self) -> None:
        """Publish the outputs at t0 and hand them to the connected inputs (what the first step starts from)."""
        for link in self.links:
            link.publish_outputs()
        for link in self.links:
            link.pull_inputs()

    def export_state(self) -> AlgorithmState:
        """The values of every port the algorithm transfers (the slaves' own states are theirs)."""
        return {"ports": [port.values[:] for port in self.ports]}

    def import_state(self, state: AlgorithmState) -> None:
        """Put the port values of ``export_state`` back (the same scenario: the same ports)."""
        for port, values in zip(self.ports, state["ports"], strict=True):
            port.values[:] = values

    def step(self, k: int, t_s: float) -> bool:  # pragma: no cover - abstract
        """Advance macro step k from t_k = ``t_s``; False when a slave ended the run by itself."""
        raise NotImplementedError

    def step_by(self, t_s: float, step_s: float) -> bool:
        """Advance every slave from ``t_s`` by ``step_s`` (variable steps: every step multiple must be 1)."""
        for link in self.links:
            link.step_s = step_s
        return self.step(0, t_s)


def _split(links: Sequence[SlaveLinks]) -> tuple[tuple[SlaveLinks, ...], tuple[SlaveLinks, ...]]:
    """(slaves that step concurrently, slaves that step in this thread)."""
    return (tuple(link for link in links if link.slave.steps_concurrently),
            tuple(link for link in links if not link.slave.steps_concurrently))


def _step_together(concurrent: Sequence[SlaveLinks], inline: Sequence[SlaveLinks], t_s: float) -> bool:
    """Start every concurrent slave, step the others meanwhile, then wait for the concurrent ones."""
    for link in concurrent:
        link.slave.start_step(t_s, link.step_s)
    alive = True
    for link in inline:
        alive &= link.slave.do_step(t_s, link.step_s)
    for link in concurrent:
        alive &= link.slave.finish_step()
    return alive


class Jacobi(Algorithm):
    """Every due slave gets the outputs of t_k, then all step (at the same time when they can)."""

    def __init__(self, links: Mapping[str, SlaveLinks], order: Sequence[str], step_ns: int):
        super().__init__(links, order, step_ns)
        self.groups = [_split(due) for due in self.schedule]

    def step(self, k: int, t_s: float) -> bool:
        slot = k % self.period
        due = self.schedule[slot]
        for link in due:
            link.pull_inputs()
        concurrent, inline = self.groups[slot]
        if concurrent:
            alive = _step_together(concurrent, inline, t_s)
        else:
            alive = True
            for link in due:
                alive &= link.slave.do_step(t_s, link.step_s)
        for link in due:
            link.publish_outputs()
        return alive


class GaussSeidel(Algorithm):
    """Due slaves step in the connection order, each reading what its predecessors have just produced.

    Slaves that step concurrently are grouped into stages of mutually independent slaves (``gauss_seidel_stages``)
    that step at the same time; the result is the same as stepping them one after another.
    """

    def __init__(self, links: Mapping[str, SlaveLinks], order: Sequence[str], step_ns: int,
                 connections: Sequence[Connection] = ()):
        super().__init__(links, order, step_ns)
        self.stages = [gauss_seidel_stages(due, connections) if _split(due)[0] else None for due in self.schedule]

    def step(self, k: int, t_s: float) -> bool:
        slot = k % self.period
        stages = self.stages[slot]
        alive = True
        if stages is None:
            for link in self.schedule[slot]:
                link.pull_inputs()
                alive &= link.slave.do_step(t_s, link.step_s)
                link.publish_outputs()
            return alive
        for stage, (concurrent, inline) in stages:
            for link in stage:
                link.pull_inputs()
            alive &= _step_together(concurrent, inline, t_s)
            for link in stage:
                link.publish_outputs()
        return alive


def gauss_seidel_stages(due: Sequence[SlaveLinks], connections: Sequence[Connection]):
    """The due slaves (in Gauss–Seidel order) grouped into stages that may step together.

    A slave goes to a stage after every earlier slave it reads from (it needs their new outputs), and to no
    stage before an earlier slave that reads from it (that one needs its previous outputs: in a stage, every
    slave pulls its inputs before any steps). Returns ``[(stage, (concurrent, inline)), ...]``.
    """
    names = [link.slave.name for link in due]
    sources = {name: set() for name in names}
    for c in connections:
        if c.source.fmu in sources and c.target.fmu in sources and c.source.fmu != c.target.fmu:
            sources[c.target.fmu].add(c.source.fmu)
    level: dict[str, int] = {}
    for position, name in enumerate(names):
        earlier = names[:position]
        after_sources = [level[s] + 1 for s in earlier if s in sources[name]]
        not_before_readers = [level[r] for r in earlier if name in sources[r]]
        level[name] = max([0, *after_sources, *not_before_readers])
    stages: dict[int, list[SlaveLinks]] = {}
    for link in due:
        stages.setdefault(level[link.slave.name], []).append(link)
    return [(tuple(stage), _split(stage)) for _, stage in sorted(stages.items())]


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


def make_algorithm(kind: str, links: Mapping[str, SlaveLinks], names: Sequence[str],
                   connections: Sequence[Connection], step_ns: int) -> Algorithm:
    if kind == "gauss-seidel":
        return GaussSeidel(links, gauss_seidel_order(names, connections), step_ns, connections)
    return Jacobi(links, list(names), step_ns)
