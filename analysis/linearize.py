"""Exact linearisation of a symbolic diagram from its CasADi expressions.

Two models of the same diagram, both with named states, inputs and outputs:
- ``continuous``: d/dt x = f(x, w) for the plant, with each sampled block replaced by its
  continuous equivalent (stateless: the same map; with states: dx/dt = (x+ - x) / Ts, exact for
  forward-Euler discretisations such as our PI blocks).
- ``discrete``: the exact lifted model over one hyperperiod (the base steps of the multi-rate
  schedule, zero-order holds and RK4 included): X[n+1] = F(X[n], w[n]), y[n] = Y(X[n], w[n]).
  The injected input is held over the hyperperiod, which is exact when the opened signal comes
  from a block sampled at the hyperperiod (the slowest loop) and an approximation otherwise.

Inputs ``w`` are opened connections: the named block input receives ``w`` instead of its source.
Outputs are signal names ("block.port"). ``at`` of a loop is such a connection: the loop transfer
L = -dy/dw with y the source of that connection, in python-control's negative-feedback sense.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from jointsim.components.block import ModelError, suggest
from jointsim.systems.layout import Params, RunLayout
from jointsim.systems.master import hyperperiod_map
from jointsim.systems.rate_groups import parse_method
from jointsim.systems.run_config import RunConfig
from jointsim.systems.stepper import Stepper
from jointsim.systems.stepwise import run_stepwise

if TYPE_CHECKING:
    import control
    from jointsim.systems.diagram import Diagram


class LinearizationWarning(UserWarning):
    """The operating point was not a steady state, or a block was linearised numerically."""


@dataclass(frozen=True)
class OperatingPoint:
    """Where to linearise, named (as python-control's find_operating_point returns one): the full
    engine state ``x`` at time ``t``; ``x`` None means the start state, solved for a steady state
    with every loop closed when ``steady``."""

    t: float = 0.0
    x: np.ndarray | None = None
    steady: bool = True

    @classmethod
    def of_run(cls, result: Any) -> OperatingPoint:
        """The last state of a simulated run (e.g. drives sliding, a tool in contact)."""
        return cls(float(result.time[-1]), result.final_state, steady=False)


@dataclass
class Linearization:
    """A linear model with names; ``ss`` gives the python-control StateSpace."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float  # 0: continuous time
    states: list[str]
    inputs: list[str]
    outputs: list[str]
    operating_point: dict[str, Any] = field(default_factory=dict)

    @cached_property
    def schur(self) -> tuple[np.ndarray, np.ndarray]:
        """(T, Q): the complex Schur form A = Q T Q^H, computed once (frequency responses reuse it;
        A never changes after the linearisation, only the sign of C and D may)."""
        from scipy.linalg import schur

        return schur(self.A.astype(complex), output="complex")

    @property
    def ss(self) -> control.StateSpace:
        import control

        def names(xs: list[str]) -> list[str]:  # python-control refuses '.' in signal names
            return [x.replace(".", ":") for x in xs]

        return control.ss(self.A, self.B, self.C, self.D, self.dt if self.dt else 0,
                          states=names(self.states), inputs=names(self.inputs), outputs=names(self.outputs))

    @property
    def stuck(self) -> list[str]:
        """The friction elements stuck at the operating point, 'block (mode)'."""
        return list(self.operating_point.get("stuck", []))

    def friction_note(self) -> str:
        """How the friction stuck at the operating point was linearised, in words ('' when none was)."""
        if not self.stuck:
            return ""
        how = ("sliding at its law's slope at zero speed" if self.operating_point.get("friction", "sliding") ==
               "sliding" else "held (a rigid lock: no loop gain through it)")
        return f"friction stuck there ({', '.join(self.stuck)}) linearised as {how}"

    def closed_loop_A(self) -> np.ndarray:
        """State matrix with every opened connection closed again (w = y, same order)."""
        n = len(self.inputs)
        return self.A + self.B @ np.linalg.solve(np.eye(n) - self.D, self.C)


def connection(diagram: Diagram, at: str) -> tuple[tuple[str, str], tuple[str, str], int]:
    """((dst block, input), (src block, output), size) of a named connection: ``at`` names the
    destination input (or a source output that drives exactly one input)."""
    if "." not in at:
        raise ModelError(f"analysis point '{at}' must look like block.port")
    flat = diagram.flatten()
    source = {(c.dst, c.dst_port): (c.src, c.src_port) for c in flat.connections}
    leaf = diagram.resolve(at)
    path, port = leaf.split(".", 1)
    blk = flat.blocks[path]
    if port in blk.inputs:
        if (path, port) not in source:
            if blk.inputs[port].default is None:
                raise ModelError(f"analysis point '{at}' is an unconnected input: nothing to open")
            return (path, port), None, blk.inputs[port].size  # an input port left at its default
        return (path, port), source[(path, port)], blk.inputs[port].size
    if port in blk.outputs_spec:
        dsts = [d for d, s in source.items() if s == (path, port)]
        if len(dsts) != 1:
            names = ", ".join(f"{d[0]}.{d[1]}" for d in dsts) or "nothing"
            raise ModelError(f"analysis point '{at}' drives {names}: name the input to open instead")
        return dsts[0], (path, port), blk.outputs_spec[port].size
    known = list(blk.inputs) + list(blk.outputs_spec)
    raise ModelError(f"analysis point '{at}': block {path} has no port '{port}'{suggest(port, known)}")


def planned(plan: Any, opened: tuple[tuple[str, str], Any, int]) -> tuple[tuple[str, str], Any, int]:
    """An opened connection as the plan names its ends (an acausal element's ports are its network's)."""
    (dst, src, size), leaf = opened, plan.networks.leaf
    src = None if src is None else tuple(leaf(f"{src[0]}.{src[1]}").split(".", 1))
    return tuple(leaf(f"{dst[0]}.{dst[1]}").split(".", 1)), src, size  # type: ignore[return-value]


def _dynamic_indices(lay: Any, kind: str) -> list[int]:
    """X entries that are dynamic states (no step counter; held outputs only
    in discrete time, where they carry the zero-order holds)."""
    idx = []
    for key, sl in lay.X.slices.items():
        if key.kind in ("continuous", "discrete"):
            blk = lay.plan.blocks[key.owner]
            for sname, ssl in blk.model.x_layout.slices.items():
                if not blk.states[sname].exogenous:
                    idx.extend(range(sl.start + ssl.start, sl.start + ssl.stop))
        elif key.kind == "held" and kind == "discrete":
            idx.extend(range(sl.start, sl.stop))
    return idx


def _state_names(lay: Any, idx: list[int]) -> list[str]:
    names = []
    for i in idx:
        names.append(lay.state_name(i).replace(" (state)", ""))
    seen: dict[str, int] = {}
    out = []
    for n in names:  # vector states: number their elements
        seen[n] = seen.get(n, -1) + 1
        out.append(n if names.count(n) == 1 else f"{n}[{seen[n]}]")
    return out


@dataclass
class _Model:
    """The symbolic one-step map of a diagram with opened connections, before differentiation."""

    lay: Any
    opened: list[tuple[tuple[str, str], tuple[str, str] | None, int]]
    out_slices: list[tuple[str, slice]]
    X: Any
    W: Any
    S: Any  # selection of the opened connections (selectable models), else empty
    Z: Any  # 1: the modes blocks fix for linearisation (friction sliding), 0: the modes as found
    F_x: Any
    y: Any
    src_vals: Any
    dt: float
    k_op: int
    params: Params | None = None  # the run's parameter values (over the blocks' own)


def _model(diagram: Diagram, plan: Any, inputs: Sequence[str], outputs: Sequence[str], kind: str,
           t_op: float, selectable: bool = False, method: str = "rk4", params: Params | None = None) -> _Model:

    lay = RunLayout(plan)
    opened = [planned(plan, connection(diagram, a)) for a in inputs]
    inject = {dst: n for dst, _, n in opened}
    out_slices = []
    for name in outputs:
        leaf = plan.networks.leaf(diagram.resolve(name))
        if leaf not in lay.sig.slices:
            raise ModelError(f"linearize: output '{name}' is not a signal{suggest(leaf, list(lay.sig.slices))}")
        out_slices.append((leaf, lay.sig.slices[leaf]))
    P = lay.p0(params)
    m, h = plan.hyperperiod, plan.step
    k_op = round(t_op / h)
    if k_op % m:
        raise ModelError(f"linearize: t_op {t_op:g} s must be a whole number of hyperperiods ({m * h:g} s)")
    if kind == "discrete":
        X, W, S, Z, F_x, sig0 = _discrete_map(lay, inject, P, selectable, method)
        dt = m * h
    else:
        X, W, S, Z, F_x, sig0 = _continuous_map(lay, inject, P)
        dt = 0.0
    y = ca.vertcat(*[sig0[sl] for _, sl in out_slices]) if out_slices else ca.DM(0, 1)
    src_vals = ca.vertcat(*[sig0[lay.sig.slices[f"{src[0]}.{src[1]}"]] if src is not None
                            else ca.DM(np.asarray(plan.blocks[dst[0]].inputs[dst[1]].default, float))
                            for dst, src, _ in opened]) if opened else ca.DM(0, 1)
    return _Model(lay, opened, out_slices, X, W, S, Z, F_x, y, src_vals, dt, k_op, params)


def _discrete_map(lay: Any, inject: dict[tuple[str, str], int], P: np.ndarray, selectable: bool,
                  method: str = "rk4") -> tuple[Any, ...]:
    """(X, W, S, Z, X after one hyperperiod, signals at its start): the exact lifted model in SX,
    integrated by the run's ``method``."""

    m = lay.plan.hyperperiod
    hyper_w, eng = hyperperiod_map(lay, opened=inject, small_signal=True, selectable=selectable and bool(inject),
                                   method=method)
    # the expanded hyperperiod called on SX symbols: its Jacobians are sparse SX AD, several
    # times faster than MX AD through the call
    X, W, S = ca.SX.sym("X", lay.X.size), ca.SX.sym("W", eng.W.numel()), ca.SX.sym("S", eng.S.numel())
    Z = ca.SX.sym("Z", 1)
    F_x, sig0 = hyper_w(X, P, W, *([S] if S.numel() else []), Z)
    F_x = F_x - ca.vertcat(m, ca.DM.zeros(lay.X.size - 1))  # the step counter is not a state
    return X, W, S, Z, F_x, sig0


def _continuous_map(lay: Any, inject: dict[tuple[str, str], int], P: np.ndarray) -> tuple[Any, ...]:
    """(X, W, S, Z, dX/dt, signals): sampled blocks replaced by their continuous equivalents, in MX."""

    plan, h = lay.plan, lay.plan.step
    X = ca.MX.sym("X", lay.X.size)
    st = Stepper(lay, "rk4", inject)
    st.small_signal = True
    W, S, Z = st.W, st.S, ca.MX.sym("Z", 1)
    st.sliding = Z[0]
    t = X[0] * h
    outs, ins = st.eval_symbolic(t, X, P, {}, plan.order)
    parts = [ca.MX.zeros(1)]  # the step counter
    for key, sl in lay.X.slices.items():
        if key.kind == "step":
            continue
        path = key.owner
        blk = plan.blocks.get(path)
        if key.kind == "continuous":
            args = (t, X[sl], ins[path], P[lay.p[path]])
            model = blk.model
            parts.append(model.dyn(*args) if model.modes is None else model.dyn_frozen(*args, st.modes_of(model, args)))
        elif key.kind == "discrete":
            parts.append((blk.model.dyn(t, X[sl], ins[path], P[lay.p[path]]) - X[sl]) / blk.sample_period)
        elif sl.stop > sl.start:  # held outputs follow the block's output
            parts.append(outs[path] - X[sl])
    sig0 = ca.vertcat(*[outs[p] for p in plan.order if lay.block_sig[p].stop > lay.block_sig[p].start])
    return X, W, S, Z, ca.vertcat(*parts), sig0


def stuck_elements(lay: RunLayout, X0: np.ndarray) -> list[str]:
    """The modes a linearisation fixes that differ at the state ``X0`` from what the run has there,
    as 'block (mode)': a drive stuck at rest (its stick band) that the margins take as sliding."""
    held = [p for p in lay.cont if lay.plan.blocks[p].model.mode_overrides]
    if not held:
        return []
    st = Stepper(lay, "rk4")
    st.small_signal = True
    X, P = ca.MX.sym("X", lay.X.size), lay.p0()
    t = X[0] * lay.plan.step
    _, ins = st.eval_symbolic(t, X, P, {p: X[lay.hold[p]] for p in lay.disc}, lay.cont)
    found = []
    for path in held:
        model = lay.plan.blocks[path].model
        actual = np.asarray(ca.Function("m", [X], [model.modes(t, X[lay.xc[path]], ins[path], P[lay.p[path]])])(X0))
        for name, (sl, value) in model.mode_overrides.items():
            if np.any(actual.ravel()[sl] != value):
                block = lay.plan.blocks[path]  # a network's mode by the element it belongs to
                found.append(block.mode_label(name) if hasattr(block, "mode_label") else f"{path} ({name})")
    return found


def _operating_point(md: _Model, kind: str, x_op: np.ndarray | None, steady: bool) -> tuple[np.ndarray, np.ndarray]:
    """(X0, w0): the given state or a steady state with every loop closed, and the opened signals there."""
    closed = ca.DM.zeros(md.S.numel())  # selectable models: every connection on its own source
    as_run = [ca.substitute(ca.substitute(e, md.S, closed), md.Z, ca.DM.zeros(1)) for e in (md.F_x, md.y, md.src_vals)]
    f_all = ca.Function("lin", [md.X, md.W], as_run)  # the operating point: the modes as the run has them
    X0 = md.lay.x0(md.params) if x_op is None else np.asarray(x_op, float).copy()
    X0[0] = md.k_op
    if steady and x_op is None:
        X0 = _steady_state(f_all, X0, _dynamic_indices(md.lay, kind), md.W.numel(), kind)
    w0 = np.asarray(f_all(X0, np.zeros(md.W.numel()))[2]).ravel() if md.W.numel() else np.zeros(0)
    return X0, w0


def _jacobians(md: _Model) -> ca.Function:
    """(X, W, S, Z) -> A, B, C, D; Z = 1 takes the modes as linearised (friction sliding)."""
    return ca.Function("lin_jacobians", [md.X, md.W, md.S, md.Z],
                       [ca.jacobian(md.F_x, md.X), ca.jacobian(md.F_x, md.W), ca.jacobian(md.y, md.X),
                        ca.jacobian(md.y, md.W)])


FRICTION_AT_REST = ("sliding", "held")  # how a friction element stuck at the operating point is linearised


def _sliding(friction: str) -> float:
    if friction not in FRICTION_AT_REST:
        raise ModelError(f"linearize: friction '{friction}' must be one of {', '.join(FRICTION_AT_REST)}")
    return 1.0 if friction == "sliding" else 0.0


def _assemble(md: _Model, kind: str, ABCD: Sequence[np.ndarray], X0: np.ndarray, w0: np.ndarray, t_op: float,
              opened: Sequence[Any], out_slices: Sequence[Any], numerics: dict[str, Any]) -> Linearization:
    idx = _dynamic_indices(md.lay, kind)
    A, B, C, D = ABCD
    A, B, C = A[np.ix_(idx, idx)], B[idx, :], C[:, idx]
    in_names = [f"{dst[0]}.{dst[1]}" + (f"[{i}]" if n > 1 else "") for dst, _, n in opened for i in range(n)]
    out_names = [f"{name}" + (f"[{i}]" if sl.stop - sl.start > 1 else "")
                 for name, sl in out_slices for i in range(sl.stop - sl.start)]
    names = _state_names(md.lay, idx)
    op = {"t": t_op, "states": dict(zip(names, map(float, X0[idx]))),
          "units": {n: md.lay.state_unit(i) for n, i in zip(names, idx)},
          "opened": {n: float(v) for n, v in zip(in_names, w0)}, **numerics}
    return Linearization(A, B, C, D, md.dt, names, in_names, out_names, op)


def _symbolic(plan: Any, kind: str) -> bool:
    """True when the planned diagram is symbolic (exact linearisation); FMU diagrams are discrete only."""
    if kind not in ("discrete", "continuous"):
        raise ModelError(f"linearize: kind '{kind}' must be discrete or continuous")
    if plan.symbolic:
        return True
    if kind == "continuous":
        raise ModelError("linearize: diagrams with FMU blocks give discrete-time models (kind='discrete')")
    return False


def linearize(diagram: Diagram, inputs: Sequence[str] = (), outputs: Sequence[str] = (),
              kind: str = "discrete", step: float | None = None, t_op: float = 0.0,
              x_op: np.ndarray | None = None, steady: bool = True, op: OperatingPoint | None = None,
              method: str | None = None, friction: str = "sliding", params: Params | None = None,
              config: RunConfig | None = None) -> Linearization:
    """Linear model from opened connections ``inputs`` to signals ``outputs`` at an operating
    point: ``x_op`` (full engine state), or a steady-state solve from the start state (with the
    loops closed), at time ``t_op``; ``op`` gives the three as one OperatingPoint. ``kind``: discrete (exact
    lifted) | continuous. ``step`` and ``method``: the base step and integration method of the
    lifted model (give the run's: an RK4 step over a whole controller period can make a stable
    loop look unstable); by default the run's (``config``, else the diagram's ``run``), as its runs
    use; ``params``: parameter values over the run's, the diagram unchanged. ``friction``: a friction
    element stuck at the operating point is linearised
    'sliding' (its law's slope at zero speed; the default) or 'held' (a rigid lock: no loop gain
    through it); the elements that were stuck are listed in ``operating_point['stuck']``."""
    if op is not None:
        t_op, x_op, steady = op.t, op.x, op.steady
    sliding = _sliding(friction)
    step, method, params = run_numerics(diagram, step, method, params, config)
    plan = diagram.plan(step)
    if not _symbolic(plan, kind):
        return _linearize_numerically(diagram, inputs, outputs, step, t_op, method=method, params=params)
    md = _model(diagram, plan, inputs, outputs, kind, t_op, method=method, params=params)
    X0, w0 = _operating_point(md, kind, x_op, steady)
    ABCD = [np.array(M) for M in _jacobians(md)(X0, w0, np.zeros(0), sliding)]
    return _assemble(md, kind, ABCD, X0, w0, t_op, md.opened, md.out_slices, _numerics(md, kind, method, friction, X0))


def run_numerics(diagram: Diagram, step: float | None, method: str | None, params: Params | None = None,
                 config: RunConfig | None = None) -> tuple[float | None, str, Params | None]:
    """The base step, method and parameter values a linearisation of ``diagram`` uses: those given,
    else the run's (``config``, else the diagram's ``run``: what its runs use; see
    ``linearisation_method``), else the fastest sample period and RK4; ``params`` are added to the run's."""
    run = config or diagram.run
    merged = {**run.params, **(params or {})}
    return (run.step if step is None else step), (method or linearisation_method(run.method)), (merged or None)


def linearisation_method(method: str) -> str:
    """The method a linearisation takes from a run: the run's own, except that a multirate spec gives
    its base-step method. Its long steps' coupling shifts the loops' high-frequency response: on the
    collision flagship the gain margins came out 6.5 dB above those by RK4 at 50 us and at 25 us (which
    agree), a margin no design review should get. A spec asked for by name is linearised as given."""
    spec = parse_method(method)
    return spec.default if spec.groups else method


def _numerics(md: _Model, kind: str, method: str, friction: str, X0: np.ndarray) -> dict[str, Any]:
    """What the operating point record says of how the model was made: step, method, friction."""
    return {"step": md.lay.plan.step, "method": method if kind == "discrete" else "continuous equivalent",
            "friction": friction, "stuck": stuck_elements(md.lay, X0)}


def linearize_each(diagram: Diagram, pairs: Sequence[tuple[str, str]], kind: str = "discrete",
                   step: float | None = None, t_op: float = 0.0, x_op: np.ndarray | None = None,
                   steady: bool = True, op: OperatingPoint | None = None, method: str | None = None,
                   friction: str = "sliding", params: Params | None = None,
                   config: RunConfig | None = None) -> list[Linearization]:
    """One model per (input, output) pair with only that input opened, the other connections closed:
    the same as ``linearize(diagram, [input], [output])`` for each pair, from one symbolic build and
    one differentiation (each opened connection is switched by a 0/1 selector)."""
    if op is not None:
        t_op, x_op, steady = op.t, op.x, op.steady
    sliding = _sliding(friction)
    step, method, params = run_numerics(diagram, step, method, params, config)
    inputs = [i for i, _ in pairs]
    plan = diagram.plan(step) if len(set(inputs)) == len(inputs) > 1 and kind == "discrete" else None
    if plan is None or not _symbolic(plan, kind):  # one loop, a repeated input, continuous, FMUs: one by one
        return [linearize(diagram, [i], [o], kind, step, t_op, x_op, steady, method=method, friction=friction,
                          params=params) for i, o in pairs]
    md = _model(diagram, plan, inputs, [o for _, o in pairs], kind, t_op, selectable=True, method=method,
                params=params)
    X0, w0 = _operating_point(md, kind, x_op, steady)
    jac = _jacobians(md)
    numerics = _numerics(md, kind, method, friction, X0)
    models, col, row = [], 0, 0
    for k, (opened, out) in enumerate(zip(md.opened, md.out_slices)):
        n_in, n_out = opened[2], out[1].stop - out[1].start
        A, B, C, D = (np.array(M) for M in jac(X0, w0, np.eye(len(pairs))[k], sliding))
        cols, rows = slice(col, col + n_in), slice(row, row + n_out)
        models.append(_assemble(md, kind, [A, B[:, cols], C[rows, :], D[rows, cols]], X0, w0[cols], t_op,
                                [opened], [out], numerics))
        col, row = col + n_in, row + n_out
    return models


def _steady_state(f_all: ca.Function, X0: np.ndarray, idx: list[int], nw: int, kind: str) -> np.ndarray:
    """Gauss-Newton on the closed loop (w = source values): F(X) = X (discrete) or f(X) = 0."""
    X = X0.copy()
    sel = np.array(idx, int)
    Xs = ca.MX.sym("Xs", X.size)

    def closed(Xv: Any) -> Any:
        w = f_all(Xv, ca.MX.zeros(nw))[2] if nw else ca.MX(0, 1)
        F = f_all(Xv, w)[0]
        return F - Xv if kind == "discrete" else F

    res = closed(Xs)[sel]
    R = ca.Function("res", [Xs], [res, ca.jacobian(res, Xs)[:, sel]])
    for _ in range(30):
        r, J = (np.array(v) for v in R(X))
        r = r.ravel()
        if np.linalg.norm(r) < 1e-12 * max(1.0, np.linalg.norm(X[sel])):
            return X
        dx, *_ = np.linalg.lstsq(J, -r, rcond=None)
        X[sel] += dx
    if np.linalg.norm(np.array(R(X)[0])) > 1e-6 * max(1.0, np.linalg.norm(X[sel])):
        warnings.warn("no steady state found from the start state; linearising there", LinearizationWarning,
                      stacklevel=3)
        return X0
    return X


def _linearize_numerically(diagram: Diagram, inputs: Sequence[str], outputs: Sequence[str],
                           step: float | None, t_op: float, horizon: int = 400, method: str = "rk4",
                           params: Params | None = None) -> Linearization:
    """Finite-difference linearisation of a diagram with FMU blocks (their states are hidden):
    the response of the lifted map to an impulse on the opened input, held for one hyperperiod at
    t_op, from two deterministic stepwise runs (with and without it), realised as a state-space
    model by the eigensystem realisation algorithm (ERA). ``horizon``: hyperperiods recorded."""

    plan = diagram.plan(step)
    fmus = [p for p, b in plan.blocks.items() if not b.is_symbolic]
    warnings.warn(f"diagram {diagram.name}: FMU blocks {', '.join(fmus)} have no symbolic equations; "
                  "linearised by finite differences (impulse response + ERA)", LinearizationWarning, stacklevel=3)
    if len(inputs) != 1:
        raise ModelError("finite-difference linearisation opens one connection at a time")
    dst, src, size = planned(plan, connection(diagram, inputs[0]))
    if size != 1:
        raise ModelError(f"finite-difference linearisation: '{inputs[0]}' must carry one signal")
    lay = RunLayout(plan)
    m, h = plan.hyperperiod, plan.step
    k_op = round(t_op / h)
    if k_op % m:
        raise ModelError(f"linearize: t_op {t_op:g} s must be a whole number of hyperperiods ({m * h:g} s)")
    n_steps = k_op + horizon * m
    out_slices = [lay.sig.slices[plan.networks.leaf(diagram.resolve(o))] for o in outputs]
    # the operating trajectory: the closed loop up to t_op, then the opened input held at its value
    _, S0, _, stop = run_stepwise(lay, method, "gauss-seidel", 1, n_steps, False, params=params)
    if stop:
        raise ModelError(f"finite-difference linearisation: the closed loop stopped: {stop}")
    if src is None:
        w_base = np.full(n_steps + 1, float(plan.blocks[dst[0]].inputs[dst[1]].default[0]))
    else:
        w_base = S0[:, lay.sig.slices[f"{src[0]}.{src[1]}"]][:, 0].copy()
    w_base[k_op:] = w_base[k_op]
    delta = 1e-4 * max(1.0, abs(w_base[k_op]))

    def response(pulse: float) -> np.ndarray:
        def w(k: int) -> float:
            return w_base[min(k, n_steps)] + (pulse if k_op <= k < k_op + m else 0.0)

        _, S, _, halted = run_stepwise(lay, method, "gauss-seidel", 1, n_steps, False, inject={dst: w}, params=params)
        if halted:
            raise ModelError(f"finite-difference linearisation: a perturbed run stopped: {halted}")
        return np.column_stack([S[k_op::m, sl] for sl in out_slices])

    markov = (response(delta) - response(0.0)) / delta  # row j: y[k_op + j m] per unit input at k_op
    A, B, C, D = _era(markov)
    names = [f"era[{i}]" for i in range(A.shape[0])]
    out_names = [str(o) for o in outputs]
    return Linearization(A, B, C, D, m * h, names, [f"{dst[0]}.{dst[1]}"], out_names,
                         {"t": t_op, "method": f"finite differences + ERA ({method})", "step": h, "states": {}})


def _era(markov: np.ndarray, tol: float = 1e-7, max_order: int = 60) -> tuple[np.ndarray, ...]:
    """Minimal realisation (A, B, C, D) of a single-input impulse response (rows: time, cols: outputs)."""
    p = markov.shape[1]
    D = markov[0][:, None]
    h = markov[1:]
    r = (len(h) - 1) // 2
    H0 = np.vstack([np.hstack([h[i + j][:, None] for j in range(r)]) for i in range(r)])
    H1 = np.vstack([np.hstack([h[i + j + 1][:, None] for j in range(r)]) for i in range(r)])
    U, sv, Vt = np.linalg.svd(H0)
    n = int(min(max_order, max(1, np.sum(sv > tol * sv[0])))) if sv[0] > 0 else 1
    Si = np.diag(1 / np.sqrt(sv[:n]))
    Sh = np.diag(np.sqrt(sv[:n]))
    A = Si @ U[:, :n].T @ H1 @ Vt[:n].T @ Si
    B = (Sh @ Vt[:n])[:, :1]
    C = (U[:, :n] @ Sh)[:p]
    return A, B, C, D
