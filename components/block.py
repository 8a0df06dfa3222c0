"""The Block base: declared ports, parameters and states, and equations as CasADi expressions.

A block holds structure and parameter values, never run state: a run's state vector belongs to
the master. Subclasses declare ports/states in ``declare()`` and give their equations in
``outputs``, ``derivatives`` (continuous blocks) or ``update`` (discrete blocks, period > 0),
each a function of (t, x, u, p) given as dicts of CasADi ``SX`` symbols. The same expressions
give the compiled simulation, exact Jacobians (feedthrough, linearisation) and exported C code.
"""

from __future__ import annotations

import difflib
import hashlib
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from .ports import Energy, FlangeSpec, PortRef, PortSpec, Quantity

SymDict = dict[str, ca.SX]
# CasADi's rule for the function names built from symbolic blocks' names: a letter, then letters,
# digits and single underscores between them (so also no trailing underscore); other names (FMU
# blocks, diagrams) are identifiers. Always fullmatch: `$` would let "x\n" pass.
_NAME = re.compile(r"[A-Za-z](?:_?[A-Za-z0-9])*")
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class ModelError(ValueError):
    """A block, port, parameter or diagram is declared or used wrongly."""


def suggest(name: str, candidates: Sequence[str]) -> str:
    """A ' (did you mean ...?)' hint for a mistyped name, or a list of what exists."""
    close = difflib.get_close_matches(name, list(candidates), n=1)
    if close:
        return f" (did you mean '{close[0]}'?)"
    return f" (known: {', '.join(sorted(candidates)) or 'none'})"


def check_name(kind: str, name: str, casadi: bool = True) -> str:
    """``name`` if it is a valid name of a ``kind`` (block, port, ...), else a ModelError saying the
    rule; ``casadi``: the name becomes part of CasADi function names (symbolic blocks and their parts)."""
    if casadi and not (isinstance(name, str) and _NAME.fullmatch(name)):
        raise ModelError(f"{kind} name {name!r} must start with a letter and hold letters, digits and single "
                         "underscores between them (no leading, trailing or double _)")
    if not (isinstance(name, str) and _IDENTIFIER.fullmatch(name)):
        raise ModelError(f"{kind} name {name!r} must be an identifier (letters, digits, _)")
    return name


@dataclass(frozen=True)
class Parameter:
    """A block parameter: default value, SI unit, bounds and an optional extra check.

    ``check`` receives the value as a float array and returns an error text or None.
    ``source`` cites where a paper value comes from (paper, table or equation).
    """

    name: str
    default: float | Sequence[float] | Sequence[Sequence[float]]
    unit: str = "1"
    description: str = ""
    lower: float | None = None
    upper: float | None = None
    positive: bool = False
    check: Callable[[np.ndarray], str | None] | None = None
    source: str = ""
    from_run: str = ""  # "step": left at its default, the run puts its integration step here (RunLayout.p0)

    @property
    def shape(self) -> tuple[int, ...]:
        return np.shape(self.default)

    def validate(self, block: str, value: Any) -> np.ndarray:
        """The value as a float array of the declared shape, or a ModelError naming it."""
        where = f"parameter {block}.{self.name} [{self.unit}]"
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise ModelError(f"{where}: expected a number or array, got {value!r}") from None
        if arr.shape != self.shape:
            if arr.size == 1 and self.shape == ():
                arr = arr.reshape(())
            else:
                raise ModelError(f"{where}: expected shape {self.shape or 'scalar'}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ModelError(f"{where}: must be finite, got {value!r}")
        if self.positive and np.any(arr <= 0):
            raise ModelError(f"{where}: must be > 0, got {_fmt(arr)}")
        if self.lower is not None and np.any(arr < self.lower):
            raise ModelError(f"{where}: must be >= {self.lower}, got {_fmt(arr)}")
        if self.upper is not None and np.any(arr > self.upper):
            raise ModelError(f"{where}: must be <= {self.upper}, got {_fmt(arr)}")
        if self.check is not None:
            problem = self.check(arr)
            if problem:
                raise ModelError(f"{where}: {problem}")
        return arr


def _fmt(arr: np.ndarray) -> str:
    return f"{float(arr):g}" if arr.ndim == 0 else np.array2string(arr, precision=4)


def symmetric_positive_definite(arr: np.ndarray) -> str | None:
    """Check for matrix parameters such as impedance stiffness and damping."""
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        return "expected a square matrix"
    if not np.allclose(arr, arr.T, rtol=1e-9, atol=1e-12):
        return "must be symmetric"
    if np.min(np.linalg.eigvalsh(arr)) <= 0:
        return "must be positive definite"
    return None


@dataclass(frozen=True)
class StateSpec:
    """A state of a block: continuous for continuous blocks, discrete for sampled ones.
    ``bound``: the largest physically meaningful magnitude; beyond it the run is stopped."""

    name: str
    quantity: Quantity | None
    size: int = 1
    start: tuple[float, ...] | str = (0.0,)  # values, or the name of a parameter holding them
    bound: float = np.inf
    exogenous: bool = False  # e.g. a noise generator: not part of a linearisation or steady state
    recorded: bool = True  # kept in a run's history (False: a large internal buffer nobody plots)


@dataclass
class Layout:
    """Offsets of named entries inside one concatenated vector (names are strings or typed keys)."""

    slices: dict[Any, slice] = field(default_factory=dict)
    size: int = 0

    def add(self, name: Any, n: int) -> slice:
        sl = slice(self.size, self.size + n)
        self.slices[name] = sl
        self.size += n
        return sl


class Block:
    """Base of every co-simulation block. See the module docstring for the contract."""

    parameters: tuple[Parameter, ...] = ()
    sample_period: float = 0.0  # s; 0 means continuous
    offset: float = 0.0  # s; first sample hit of a discrete block
    is_symbolic = True
    # energy audit (``energy=True``): (flow, kind) pairs a physical block integrates as ``work_<flow>``
    # states [J], kind actuator | external (power into the block) or dissipated (power turned to heat),
    # plus its stored energy as the output ``energy_stored`` [J]; analysis.energy sums them to a balance
    energy_flows: tuple[tuple[str, str], ...] = ()
    stores_energy = False  # audited blocks without flows (a sampled spring) still report what they store

    def __init__(self, name: str, *, sample_period: float | None = None,
                 sample_offset: float | None = None, energy: bool = False, **params: Any) -> None:
        self.name = check_name("block", name, casadi=self.is_symbolic)
        self.energy_audit = bool(energy and (self.energy_flows or self.stores_energy))
        self._mode_symbols: dict[str, tuple[Any, Any]] | None = None  # only while the model is built
        if sample_period is not None:
            self.sample_period = float(sample_period)
        if sample_offset is not None:
            self.offset = float(sample_offset)
        if self.sample_period < 0 or not np.isfinite(self.sample_period):
            raise ModelError(f"block {name}: sample_period must be >= 0 s, got {self.sample_period}")
        if self.offset < 0 or (self.sample_period and self.offset >= self.sample_period):
            raise ModelError(f"block {name}: offset must be in [0, sample_period), got {self.offset}")
        specs = {p.name: p for p in self.parameters}
        self.values: dict[str, np.ndarray] = {}
        for pname, spec in specs.items():
            self.values[pname] = spec.validate(name, params.pop(pname, spec.default))
        if params:
            unknown = next(iter(params))
            raise ModelError(f"block {name} ({type(self).__name__}) has no parameter "
                             f"'{unknown}'{suggest(unknown, list(specs))}")
        self.inputs: dict[str, PortSpec] = {}
        self.outputs_spec: dict[str, PortSpec] = {}
        self.flanges: dict[str, FlangeSpec] = {}
        self.states: dict[str, StateSpec] = {}
        self.declare()
        if self.energy_audit:
            self.add_output("energy_stored", Energy, description="energy stored in the block")
            if self.energy_flows and self.is_discrete:
                raise ModelError(f"block {name}: a sampled block cannot integrate its power flows "
                                 f"({', '.join(f for f, _ in self.energy_flows)}) for the energy audit")
            for flow, _kind in self.energy_flows:
                self.add_state(f"work_{flow}", Energy)

    def audited(self, values: SymDict, stored: Any = None, **flows: Any) -> SymDict:
        """``values`` (a block's outputs or derivatives) with its energy terms added when the block
        is audited: pass ``stored`` from ``outputs`` and the flows' powers [W] from ``derivatives``."""
        if not self.energy_audit:
            return values
        if stored is not None:
            return {**values, "energy_stored": stored}
        declared = {flow for flow, _ in self.energy_flows}
        return {**values, **{f"work_{k}": v for k, v in flows.items() if k in declared}}

    # ----- declaration -------------------------------------------------------------------
    def declare(self) -> None:
        """Subclasses add their ports and states here (may depend on parameter values)."""

    def add_input(self, name: str, quantity: Quantity | None, size: int | None = None,
                  default: float | Sequence[float] | None = None, description: str = "") -> None:
        size = size or (quantity.size if quantity else 1)
        dflt = None if default is None else tuple(np.broadcast_to(np.asarray(default, float), (size,)))
        self._add_port(PortSpec(name, "in", _sized(quantity, size), size, dflt, description))

    def add_output(self, name: str, quantity: Quantity | None, size: int | None = None,
                   description: str = "") -> None:
        size = size or (quantity.size if quantity else 1)
        self._add_port(PortSpec(name, "out", _sized(quantity, size), size, None, description))

    def add_flange(self, name: str, kind: str = "rotational", size: int = 1) -> None:
        """A network flange (acausal elements, components.acausal)."""
        check_name("flange", name)
        if kind not in ("rotational", "translational"):
            raise ModelError(f"block {self.name}: flange {name} has kind {kind!r}; expected rotational|translational")
        self.flanges[name] = FlangeSpec(name, kind, size)  # type: ignore[arg-type]

    def add_state(self, name: str, quantity: Quantity | None, size: int | None = None,
                  start: float | Sequence[float] | str = 0.0, bound: float = np.inf,
                  exogenous: bool = False, recorded: bool = True) -> None:
        """Declare a state; ``start`` may name a parameter so that overrides move it; ``recorded``
        False keeps it out of the run's history (it is integrated all the same)."""
        check_name("state", name)
        size = size or (quantity.size if quantity else 1)
        if isinstance(start, str):
            if start not in self.values:
                raise ModelError(f"block {self.name}: state {name} starts from unknown parameter {start}")
            st: tuple[float, ...] | str = start
        else:
            st = tuple(np.broadcast_to(np.asarray(start, float), (size,)))
        self.states[name] = StateSpec(name, _sized(quantity, size), size, st, float(bound), exogenous, recorded)

    def _add_port(self, spec: PortSpec) -> None:
        for part in spec.name.split("."):
            check_name("port", part)
        if spec.name in self.inputs or spec.name in self.outputs_spec:
            raise ModelError(f"block {self.name}: port {spec.name} declared twice")
        (self.inputs if spec.direction == "in" else self.outputs_spec)[spec.name] = spec

    # ----- equations (override) ----------------------------------------------------------
    def outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        """Output values; for a discrete block evaluated at its sample hits (then held)."""
        return {}

    def derivatives(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        """Time derivatives of the continuous states (continuous blocks)."""
        return {}

    def exact_step(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict, h: ca.SX) -> SymDict | None:
        """The continuous states ``h`` seconds on with the inputs held, where the block knows the exact
        solution (linear dynamics); the integration method "exact" uses it. None: it has none."""
        return None

    def mode(self, name: str, condition: Any, small_signal: bool | None = None) -> Any:
        """Use in ``derivatives`` for a switching condition (stick or slip, contact or not): the
        integrator decides it once per step, at the step's start, and keeps it through its stages
        (the major/minor step semantics of fixed-step solvers): RK4 keeps its order within each
        mode instead of blending branches that its stages straddle. ``condition`` depends on the
        block's state, inputs and parameters only. ``small_signal``: the value the mode takes in a
        linearisation (a friction element's stick band: False, so a drive at rest is linearised as
        sliding, not as a rigid lock with no loop gain); None: as found at the operating point.
        Outside model building it is the condition."""
        modes = self._mode_symbols
        if modes is None:
            return condition
        check_name("mode", name)
        if name in modes:
            raise ModelError(f"block {self.name}: mode '{name}' declared twice")
        size = condition.numel() if hasattr(condition, "numel") else 1
        symbol = ca.SX.sym(f"mode_{name}", size)
        modes[name] = (symbol, condition, small_signal)
        return symbol

    def update(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict:
        """Next values of the discrete states at a sample hit (discrete blocks)."""
        return {}

    def small_signal_outputs(self, t: ca.SX, x: SymDict, u: SymDict, p: SymDict) -> SymDict | None:
        """Outputs for linearisation where ``outputs`` has no useful derivative (a quantiser:
        floor() differentiates to zero); None: linearise ``outputs`` itself."""
        return None

    # ----- queries -----------------------------------------------------------------------
    @property
    def is_discrete(self) -> bool:
        return self.sample_period > 0

    def port(self, name: str) -> PortSpec:
        spec = self.inputs.get(name) or self.outputs_spec.get(name)
        if spec is None:
            known = list(self.inputs) + list(self.outputs_spec) + list(self.flanges)
            raise ModelError(f"block {self.name} has no port '{name}'{suggest(name, known)}")
        return spec

    def __getattr__(self, name: str) -> PortRef:
        # Only reached when normal lookup fails: block.tau -> PortRef("block", "tau").
        d = self.__dict__
        if name.startswith("_") or "inputs" not in d:
            raise AttributeError(name)
        if name in d["inputs"] or name in d["outputs_spec"] or name in d["flanges"]:
            return PortRef(d["name"], name)
        raise AttributeError(f"block {d['name']} has no port or attribute '{name}'")

    def set_parameter(self, name: str, value: Any) -> None:
        specs = {p.name: p for p in self.parameters}
        if name not in specs:
            raise ModelError(f"block {self.name} ({type(self).__name__}) has no parameter "
                             f"'{name}'{suggest(name, list(specs))}")
        self.values[name] = specs[name].validate(self.name, value)

    def values_with(self, overrides: dict[str, Any]) -> dict[str, np.ndarray]:
        """This block's parameter values with ``overrides`` (name -> value) validated and put in,
        the block itself unchanged (a run's parameters, as a context)."""
        specs = {p.name: p for p in self.parameters}
        values = dict(self.values)
        for name, value in overrides.items():
            if name not in specs:
                raise ModelError(f"block {self.name} ({type(self).__name__}) has no parameter "
                                 f"'{name}'{suggest(name, list(specs))}")
            values[name] = specs[name].validate(self.name, value)
        return values

    @property
    def parameter_vector(self) -> np.ndarray:
        return self.parameter_vector_of(self.values)

    def parameter_vector_of(self, values: dict[str, np.ndarray]) -> np.ndarray:
        if not values:
            return np.zeros(0)
        return np.concatenate([np.ravel(values[p.name], order="F") for p in self.parameters])

    def state_start(self, values: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """The states' start values; a state may start from a parameter (of ``values``, default the block's)."""
        values = self.values if values is None else values
        parts = [np.broadcast_to(values[s.start], (s.size,)) if isinstance(s.start, str)
                 else np.asarray(s.start) for s in self.states.values()]
        return np.concatenate(parts).astype(float) if parts else np.zeros(0)

    # ----- symbolic model ----------------------------------------------------------------
    @cached_property
    def model(self) -> SymbolicModel:
        return SymbolicModel(self)

    def feedthrough(self) -> set[tuple[str, str]]:
        """(input, output) pairs where the output depends directly on the input."""
        return self.model.feedthrough

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


def _sized(q: Quantity | None, size: int) -> Quantity | None:
    return None if q is None else q(size)


class Declared(dict):
    """The x / u / p dictionaries a block's equations receive: a name the block did not declare is a
    ModelError that names the block, the kind and what is declared (not a bare KeyError)."""

    def __init__(self, block: str, kind: str, items: dict[str, Any]) -> None:
        super().__init__(items)
        self.block, self.kind = block, kind

    def __missing__(self, key: str) -> Any:
        raise ModelError(f"block {self.block}: its equations use {self.kind} '{key}', which it does not declare"
                         f"{suggest(str(key), list(self))}; declared: {', '.join(self) or 'none'}")


def _equations(block: Block, method: str, *args: Any) -> Any:
    """Call ``block.<method>`` on symbols, turning the errors a first block typically hits into advice."""
    try:
        return getattr(block, method)(*args)
    except RuntimeError as exc:
        if "truth value" in str(exc):
            raise ModelError(f"block {block.name}: {method}() used a Python if / and / or / min / max on a "
                             "symbolic value, which has no truth value while the model is built; write "
                             "ca.if_else(condition, a, b), ca.logic_and / ca.logic_or, ca.fmin / ca.fmax") from None
        raise


class SymbolicModel:
    """CasADi functions of one block: ``out(t, x, u, p) -> y`` and ``dyn(t, x, u, p) -> dx | x+``."""

    def __init__(self, block: Block) -> None:
        self.block = block
        self.modes: ca.Function | None = None  # continuous blocks with modes (see Block.mode)
        self.dyn_frozen: ca.Function | None = None
        self.modes_small_signal: ca.Function | None = None  # the modes a linearisation uses (Block.mode)
        self.mode_overrides: dict[str, tuple[slice, float]] = {}
        self.u_layout, self.y_layout, self.x_layout, self.p_layout = Layout(), Layout(), Layout(), Layout()
        for n, s in block.inputs.items():
            self.u_layout.add(n, s.size)
        for n, s in block.outputs_spec.items():
            self.y_layout.add(n, s.size)
        for n, s in block.states.items():
            self.x_layout.add(n, s.size)
        for prm in block.parameters:
            self.p_layout.add(prm.name, int(np.prod(prm.shape)) if prm.shape else 1)
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", self.x_layout.size)
        u = ca.SX.sym("u", self.u_layout.size)
        p = ca.SX.sym("p", self.p_layout.size)
        xd = Declared(block.name, "state", {n: x[sl] for n, sl in self.x_layout.slices.items()})
        ud = Declared(block.name, "input", {n: u[sl] for n, sl in self.u_layout.slices.items()})
        pd = Declared(block.name, "parameter", {})
        for prm in block.parameters:
            flat = p[self.p_layout.slices[prm.name]]
            pd[prm.name] = ca.reshape(flat, *prm.shape) if len(prm.shape) == 2 else flat
        y = self._collect("output", _equations(block, "outputs", t, xd, ud, pd), self.y_layout, block.outputs_spec)
        if block.is_discrete:
            if _equations(block, "derivatives", t, xd, ud, pd):
                raise ModelError(f"block {block.name} has continuous states but a sample period "
                                 f"of {block.sample_period:g} s; only stateless or discrete blocks "
                                 "can be sampled")
            dyn = self._collect("update", _equations(block, "update", t, xd, ud, pd), self.x_layout, block.states, xd)
        else:
            block._mode_symbols = modes = {}  # Block.mode() hands out a symbol per condition while this runs
            try:
                dyn = self._collect("derivative", _equations(block, "derivatives", t, xd, ud, pd), self.x_layout,
                                    block.states)
            finally:
                block._mode_symbols = None
            dyn = self._freeze_modes(block, dyn, modes, [t, x, u, p])
        self.out = ca.Function(f"{block.name}_out", [t, x, u, p], [y], ["t", "x", "u", "p"], ["y"])
        small = block.small_signal_outputs(t, xd, ud, pd)
        y_lin = y if small is None else self._collect("output", small, self.y_layout, block.outputs_spec)
        self.out_small_signal = ca.Function(f"{block.name}_out_lin", [t, x, u, p], [y_lin],
                                            ["t", "x", "u", "p"], ["y"])
        self.dyn = ca.Function(f"{block.name}_dyn", [t, x, u, p], [dyn], ["t", "x", "u", "p"], ["dx"])
        self.exact: ca.Function | None = None  # (t, x, u, p, h) -> x after h, inputs held (Block.exact_step)
        h = ca.SX.sym("h")
        stepped = None if block.is_discrete else block.exact_step(t, xd, ud, pd, h)
        if stepped is not None:
            x1 = self._collect("exact step", stepped, self.x_layout, block.states)
            self.exact = ca.Function(f"{block.name}_exact", [t, x, u, p, h], [x1], ["t", "x", "u", "p", "h"], ["x1"])
        self._y_expr, self._u_sym, self._dyn_expr, self._x_sym = y, u, dyn, x

    @cached_property
    def fingerprint(self) -> str:
        """sha256 of what a compiled engine is made of: every CasADi function of the model (their
        serialised expression graphs), the port, state and parameter layouts and the states' flags;
        not the parameter values or start states, which are run inputs. Equal fingerprints: the
        same equations, so an engine built for one block serves the other (systems.master)."""
        h = hashlib.sha256()
        for name, fn in sorted(vars(self).items()):
            if isinstance(fn, ca.Function):
                h.update(name.encode())
                h.update(fn.serialize().encode())
        for layout in (self.u_layout, self.y_layout, self.x_layout, self.p_layout):
            h.update(repr(sorted((k, sl.start, sl.stop) for k, sl in layout.slices.items())).encode())
        b = self.block
        h.update(repr([(s.name, s.size, s.exogenous, s.recorded) for s in b.states.values()]).encode())
        h.update(repr((type(b).__qualname__, b.sample_period, b.offset, b.is_discrete)).encode())
        return h.hexdigest()

    def _freeze_modes(self, block: Block, dyn: ca.SX, modes: dict[str, Any], args: list[ca.SX]) -> ca.SX:
        """``modes(t, x, u, p) -> m`` and ``dyn_frozen(t, x, u, p, m) -> dx`` when the block declares
        modes (both None otherwise), ``modes_small_signal`` with the modes a linearisation fixes
        (``mode_overrides``: name -> (slice of m, value)); returns dx with the modes evaluated where
        dx is (``dyn``)."""
        if not modes:
            return dyn
        m = ca.vertcat(*[sym for sym, _, _ in modes.values()])
        conditions = ca.vertcat(*[ca.SX(cond) for _, cond, _ in modes.values()])
        if ca.depends_on(conditions, m):
            raise ModelError(f"block {block.name}: a mode's condition uses another mode")
        self.modes = ca.Function(f"{block.name}_modes", args, [conditions], ["t", "x", "u", "p"], ["m"])
        self.dyn_frozen = ca.Function(f"{block.name}_dyn_frozen", [*args, m], [dyn],
                                      ["t", "x", "u", "p", "m"], ["dx"])
        small, off = [], 0
        for name, (sym, cond, fixed) in modes.items():
            n = sym.numel()
            small.append(ca.SX(cond) if fixed is None else ca.SX.ones(n) * float(fixed))
            if fixed is not None:
                self.mode_overrides[name] = (slice(off, off + n), float(fixed))
            off += n
        if self.mode_overrides:
            self.modes_small_signal = ca.Function(f"{block.name}_modes_lin", args, [ca.vertcat(*small)],
                                                  ["t", "x", "u", "p"], ["m"])
        return ca.substitute(dyn, m, conditions)

    def _collect(self, what: str, values: SymDict, layout: Layout, specs: dict[str, Any],
                 hold: SymDict | None = None) -> ca.SX:
        """Concatenate a block's returned dict in declaration order, checking names and sizes."""
        name = self.block.name
        unknown = set(values) - set(layout.slices)
        if unknown:
            u0 = sorted(unknown)[0]
            raise ModelError(f"block {name} returned {what} '{u0}' that is not declared"
                             f"{suggest(u0, list(layout.slices))}")
        parts = []
        for key, sl in layout.slices.items():
            if key in values:
                v = ca.SX(values[key])
                v = ca.reshape(v, v.numel(), 1)
                if v.numel() != sl.stop - sl.start:
                    raise ModelError(f"block {name}: {what} '{key}' has size {v.numel()}, "
                                     f"declared {sl.stop - sl.start}")
                parts.append(v)
            elif hold is not None:
                parts.append(hold[key])  # discrete state not updated: keeps its value
            else:
                raise ModelError(f"block {name} gives no {what} for '{key}'")
        return ca.vertcat(*parts) if parts else ca.SX(0, 1)

    @cached_property
    def feedthrough(self) -> set[tuple[str, str]]:
        if self._y_expr.numel() == 0 or self._u_sym.numel() == 0:
            return set()
        sp = ca.jacobian(self._y_expr, self._u_sym).sparsity()
        rows, cols = sp.get_triplet()
        pairs = set()
        uname = _index_names(self.u_layout)
        yname = _index_names(self.y_layout)
        for r, c in zip(rows, cols):
            pairs.add((uname[c], yname[r]))
        return pairs


def _index_names(layout: Layout) -> list[str]:
    names = [""] * layout.size
    for n, sl in layout.slices.items():
        for i in range(sl.start, sl.stop):
            names[i] = n
    return names
