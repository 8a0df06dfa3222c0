"""The pieces both engines share: evaluating the symbolic blocks in schedule order and integrating
all continuous states together over one base step, by the run's method (systems/integrators.py)."""

from __future__ import annotations

from typing import Any

import casadi as ca
from jointsim.components.block import ModelError

from .integrators import INTEGRATORS
from .layout import RunLayout

METHODS = tuple(INTEGRATORS)  # every method registered in systems/integrators.py


class Stepper:
    """Builds the CasADi pieces both engines share: block evaluation and the continuous step."""

    def __init__(self, lay: RunLayout, method: str, opened: dict[tuple[str, str], int] | None = None,
                 selectable: bool = False) -> None:
        """``opened``: (block, input) -> size of the inputs driven from the extra input ``W`` instead of
        their sources (analysis points, an exported FMU's inputs), in order; ``selectable``: each is
        switched by an entry of ``S`` (0: its own source, 1: W), so one model holds every
        single-opened variant."""
        if method not in METHODS:
            raise ModelError(f"unknown integration method '{method}'; expected one of {METHODS}")
        self.lay, self.plan, self.h, self.method = lay, lay.plan, lay.plan.step, method
        self.inject: dict[tuple[str, str], Any] = {}  # opened connections: (block, input) -> value
        self.select: dict[tuple[str, str], Any] = {}  # (block, input) -> its 0/1 selector
        opened = opened or {}
        self.W = ca.MX.sym("W", sum(opened.values()))
        self.S = ca.MX.sym("S", len(opened) if selectable else 0)
        off = 0
        for i, (key, n) in enumerate(opened.items()):
            self.inject[key] = self.W[off: off + n]
            if selectable:
                self.select[key] = self.S[i]
            off += n
        self.small_signal = False  # analysis: use blocks' small-signal outputs (quantisers as identity)
        # analysis: 1 takes the modes a block fixes for linearisation (friction sliding), 0 the modes
        # as found; a symbol, so one model gives the operating point (0) and the Jacobians (1)
        self.sliding: Any = None
        self.integrator = INTEGRATORS[method]
        self.kinematic_pairs = _kinematic_pairs(lay) if self.integrator.kinematic_pairs else []

    def inputs_of(self, path: str, outs: dict[str, Any]) -> Any:
        """A block's input vector from the outputs computed so far; inputs whose source is not
        evaluated yet are zeros (only valid where the block has no feedthrough from them)."""
        parts = []
        shared = self.plan.networks.shared  # a network's readout sees what its network block is given
        for port, (kind, ref, sl) in zip(self.plan.blocks[path].inputs, self.lay.inputs[path]):
            key = shared.get((path, port), (path, port))
            if key in self.inject and key not in self.select:
                parts.append(self.inject[key])
                continue
            if kind == "const":
                own = ca.MX(ref)
            elif ref in outs:
                own = outs[ref][sl]
            else:
                own = ca.MX.zeros(sl.stop - sl.start)
            if key in self.select:
                own = self.select[key] * self.inject[key] + (1 - self.select[key]) * own
            parts.append(own)
        return ca.vertcat(*parts) if parts else ca.MX(0, 1)

    def eval_symbolic(self, t: Any, X: Any, P: Any, base: dict[str, Any], evaluate: list[str],
                      ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Evaluate blocks ``evaluate`` in schedule order over outputs ``base`` of the others.
        Returns (outputs per block, complete inputs per evaluated block)."""
        lay = self.lay
        outs = dict(base)
        for path in evaluate:
            x = X[lay.xc[path]] if path in lay.xc else X[lay.xd[path]]
            model = self.plan.blocks[path].model
            fn = model.out_small_signal if self.small_signal else model.out
            outs[path] = fn(t, x, self.inputs_of(path, outs), P[lay.p[path]])
        return outs, {path: self.inputs_of(path, outs) for path in evaluate}

    def continuous_rhs(self, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any],
                       frozen: dict[str, Any] | None = None, modes: dict[str, Any] | None = None) -> Any:
        """d(continuous states)/dt with outputs of non-continuous blocks held at ``held``. Blocks
        with modes (Block.mode) use ``frozen[block]`` where given; ``modes`` collects the modes
        evaluated here (an integrator's first stage)."""
        lay = self.lay
        Xs = self._with_xc(X, xc)
        outs, ins = self.eval_symbolic(t, Xs, P, held, lay.cont)
        parts = []
        for p in lay.cont:
            model, args = self.plan.blocks[p].model, (t, Xs[lay.xc[p]], ins[p], P[lay.p[p]])
            if model.modes is None:
                parts.append(model.dyn(*args))
                continue
            m = frozen[p] if frozen is not None else self.modes_of(model, args)
            if modes is not None:
                modes[p] = m
            parts.append(model.dyn_frozen(*args, m))
        return ca.vertcat(*parts) if parts else ca.MX(0, 1)

    def modes_of(self, model: Any, args: tuple[Any, ...]) -> Any:
        """A block's modes at ``args``: as its conditions decide, or blended by ``sliding`` with those
        it fixes for linearisation (modes are 0 or 1, so the blend is exact at 0 and 1)."""
        m = model.modes(*args)
        if self.sliding is not None and model.modes_small_signal is not None:
            m = self.sliding * model.modes_small_signal(*args) + (1 - self.sliding) * m
        return m

    def _with_xc(self, X: Any, xc: Any) -> Any:
        if not self.lay.cont:
            return X
        lo = self.lay.xc[self.lay.cont[0]].start
        hi = self.lay.xc[self.lay.cont[-1]].stop
        return ca.vertcat(rows(X, 0, lo), xc, rows(X, hi))

    def xc_of(self, X: Any) -> Any:
        if not self.lay.cont:
            return X[0:0]
        return X[self.lay.xc[self.lay.cont[0]].start: self.lay.xc[self.lay.cont[-1]].stop]

    def integrate(self, t: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        """Continuous states after one base step, by the run's integration method."""
        xc = self.xc_of(X)
        if xc.numel() == 0:
            return xc
        return self.integrator.step(self, t, xc, X, P, held)

    def continuous_step_function(self) -> ca.Function:
        """(t, X, P, sig) -> continuous states at t + h, non-continuous outputs taken from sig."""
        lay = self.lay
        t = ca.MX.sym("t")
        X = ca.MX.sym("X", lay.X.size)
        P = ca.MX.sym("P", lay.P.size)
        S = ca.MX.sym("sig", lay.sig.size)
        held = {p: S[lay.block_sig[p]] for p in self.plan.order if p not in lay.cont}
        xc1 = self.integrate(t, X, P, held)
        return maybe_expand(ca.Function("cont_step", [t, X, P, S], [xc1]), self.method)


def _kinematic_pairs(lay: RunLayout) -> list[tuple[int, int]]:
    """(i, j) in the continuous-state vector where d x_i/dt is exactly the state x_j (an angle and
    its speed, a position and its velocity): the pairs semi-implicit Euler updates in order."""
    pairs, off = [], 0
    for path in lay.cont:
        model = lay.plan.blocks[path].model
        x, dx = model._x_sym, model._dyn_expr
        local = {x[k].name(): k for k in range(x.numel())} if x.numel() else {}
        for i in range(dx.numel()):
            e = dx[i]
            if e.is_symbolic() and e.name() in local and local[e.name()] != i:
                pairs.append((off + i, off + local[e.name()]))
        off += lay.xc[path].stop - lay.xc[path].start
    return pairs


def rows(X: Any, start: int, stop: int | None = None) -> Any:
    """X[start:stop] as a column; CasADi shapes an empty slice 1x0, which vertcat refuses."""
    stop = X.numel() if stop is None else stop
    return X[start:stop] if stop > start else ca.MX(0, 1)


def maybe_expand(f: ca.Function, method: str) -> ca.Function:
    """``f`` expanded to SX with its common subexpressions computed once, where the method allows."""
    return common_subexpressions(f.expand()) if INTEGRATORS[method].expand else f


def common_subexpressions(f: ca.Function) -> ca.Function:
    """The same SX function with every subexpression that occurs more than once computed once
    (CasADi's cse). The blocks build the same quantities independently (the arm's kinematics in
    its dynamics, the Cartesian law and the contact; every RK4 stage's parameter terms): on the
    collision flagship 44,570 -> 30,265 instructions per hyperperiod, sin and cos 428 -> 73 each.
    It merges only identical operations on identical operands, so every value keeps its bits."""
    ins = f.sx_in()
    outs = ca.cse(f.call(ins))
    return ca.Function(f.name(), ins, outs, f.name_in(), f.name_out())
