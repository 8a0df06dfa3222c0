"""The pieces both engines share: evaluating the symbolic blocks in schedule order and integrating
all continuous states together over one base step, by the run's method (systems/integrators.py)."""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
from jointsim.components.block import ModelError

from .integrators import INTEGRATORS, Integrator
from .layout import RunLayout
from .rate_groups import MethodSpec, assign, expandable, parse_method
from .structure import is_multiple

METHODS = tuple(INTEGRATORS)  # every method registered in systems/integrators.py


class Stepper:
    """Builds the CasADi pieces both engines share: block evaluation and the continuous step."""

    def __init__(self, lay: RunLayout, method: str, opened: dict[tuple[str, str], int] | None = None,
                 selectable: bool = False) -> None:
        """``opened``: (block, input) -> size of the inputs driven from the extra input ``W`` instead of
        their sources (analysis points, an exported FMU's inputs), in order; ``selectable``: each is
        switched by an entry of ``S`` (0: its own source, 1: W), so one model holds every
        single-opened variant."""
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
        self.groups = self._groups(parse_method(method))
        self._run_steps = {p: (_run_step_entries(self.plan.blocks[p]), g.h) for g in self.groups if g.every > 1
                           for p in g.blocks}  # the blocks' from_run "step" parameters: their group's step
        self.carried_size = sum(g.data_size for g in self.groups if g.every > 1)

    def _groups(self, spec: MethodSpec) -> list[Group]:
        """The continuous blocks' rate groups (systems.rate_groups); with one method at the base step,
        one group of every block (the single-rate step, its expressions as before)."""
        lay = self.lay
        stateful = {p for p in lay.cont if lay.xc[p].stop > lay.xc[p].start}
        groups = []
        elements: dict[str, tuple[str, ...]] = {}  # a network block answers to its elements' paths
        for element, (hub, _rel) in self.plan.networks.members.items():
            elements[hub] = (*elements.get(hub, ()), element)
        for rate, blocks in assign(spec, lay.cont, stateful, elements):
            if not any(b in stateful for b in blocks):
                continue
            every = 1
            if rate is not None and rate.period is not None:
                every = is_multiple(rate.period, self.h) or 0
                if not every or self.plan.hyperperiod % every:
                    raise ModelError(f"method '{spec}': group '{rate}' period {rate.period:g} s must be a multiple "
                                     f"of the base step {self.h:g} s that divides the hyperperiod "
                                     f"({self.plan.hyperperiod * self.h:g} s, the sample periods' common multiple)")
            if every > 1:
                _check_modes_take_the_step(spec, rate, [self.plan.blocks[b] for b in blocks])
            groups.append(Group(self, blocks, INTEGRATORS[spec.default if rate is None else rate.method], every,
                                whole=len(groups) == 0 and not spec.groups))
        return groups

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
            outs[path] = fn(t, x, self.inputs_of(path, outs), self.params_of(path, P))
        return outs, {path: self.inputs_of(path, outs) for path in evaluate}

    def params_of(self, path: str, P: Any) -> Any:
        """A block's parameter vector; in a multirate group, a ``from_run="step"`` parameter the run
        set to the base step (RunLayout.p0) is the group's step instead."""
        p = P[self.lay.p[path]]
        if path not in self._run_steps:
            return p
        entries, h = self._run_steps[path]
        parts = [p[i] for i in range(p.numel())]
        for i in entries:
            parts[i] = ca.if_else(parts[i] == self.h, h, parts[i])
        return ca.vertcat(*parts)

    def continuous_rhs(self, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any],
                       frozen: dict[str, Any] | None = None, modes: dict[str, Any] | None = None,
                       group: Group | None = None) -> Any:
        """d(continuous states of ``group``, default every block)/dt, at those states ``xc`` and the
        other states of X, with outputs of non-continuous blocks held at ``held``. Blocks with modes
        (Block.mode) use ``frozen[block]`` where given; ``modes`` collects the modes evaluated here
        (an integrator's first stage)."""
        lay = self.lay
        blocks = lay.cont if group is None else group.blocks
        Xs = self.seen_by(group, t, X, xc)
        outs, ins = self.eval_symbolic(t, Xs, P, held, lay.cont)
        parts = []
        for p in blocks:
            model, args = self.plan.blocks[p].model, (t, Xs[lay.xc[p]], ins[p], self.params_of(p, P))
            if model.modes is None:
                parts.append(model.dyn(*args))
                continue
            m = frozen[p] if frozen is not None else self.modes_of(model, args)
            if modes is not None:
                modes[p] = m
            parts.append(model.dyn_frozen(*args, m))
        return ca.vertcat(*parts) if parts else ca.MX(0, 1)

    def exact_step(self, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any], group: Group) -> Any:
        """The states of ``group`` after its step by each block's own discretisation (Block.exact_step),
        the inputs held at their values at ``t``."""
        lay = self.lay
        Xs = self.seen_by(group, t, X, xc)
        outs, ins = self.eval_symbolic(t, Xs, P, held, lay.cont)
        parts = []
        for p in group.blocks:
            model = self.plan.blocks[p].model
            if lay.xc[p].stop == lay.xc[p].start:
                continue
            if model.exact is None:
                raise ModelError(f"method 'exact': block {p} ({type(self.plan.blocks[p]).__name__}) has no exact "
                                 "discretisation (Block.exact_step); integrate it by another method")
            parts.append(model.exact(t, Xs[lay.xc[p]], ins[p], self.params_of(p, P), group.h))
        return ca.vertcat(*parts) if parts else ca.MX(0, 1)

    def seen_by(self, group: Group | None, t: Any, X: Any, xc: Any) -> Any:
        """X as ``group`` sees it at ``t``: its own states ``xc``; during its long-period step, the
        base-step groups' states extrapolated along their rates at the step's start."""
        Xs = self.with_states(X, xc, group)
        if group is not None and group.coupled is not None:
            t0, others = group.coupled
            for other, x0, dx in others:
                Xs = self.with_states(Xs, x0 + (t - t0) * dx, other)
        return Xs

    def modes_of(self, model: Any, args: tuple[Any, ...]) -> Any:
        """A block's modes at ``args``: as its conditions decide, or blended by ``sliding`` with those
        it fixes for linearisation (modes are 0 or 1, so the blend is exact at 0 and 1)."""
        m = model.modes(*args)
        if self.sliding is not None and model.modes_small_signal is not None:
            m = self.sliding * model.modes_small_signal(*args) + (1 - self.sliding) * m
        return m

    def with_states(self, X: Any, xc: Any, group: Group | None = None) -> Any:
        """X with the continuous states of ``group`` (default: every block's, contiguous) set to ``xc``."""
        lay = self.lay
        if not lay.cont:
            return X
        if group is None or group.whole:
            lo, hi = lay.xc[lay.cont[0]].start, lay.xc[lay.cont[-1]].stop
            return ca.vertcat(rows(X, 0, lo), xc, rows(X, hi))
        pieces, at, off = [], 0, 0
        for p in group.blocks:
            sl = lay.xc[p]
            if sl.stop == sl.start:
                continue
            pieces += [rows(X, at, sl.start), xc[off: off + sl.stop - sl.start]]
            at, off = sl.stop, off + sl.stop - sl.start
        return ca.vertcat(*pieces, rows(X, at))

    def xc_of(self, X: Any) -> Any:
        if not self.lay.cont:
            return X[0:0]
        return X[self.lay.xc[self.lay.cont[0]].start: self.lay.xc[self.lay.cont[-1]].stop]

    def integrate(self, t: Any, X: Any, P: Any, held: dict[str, Any], phase: int = 0,
                  carried: Any = None) -> tuple[Any, Any]:
        """(continuous states after one base step, what multirate groups carry to the next) by the
        run's method, at base step ``phase`` of the hyperperiod. A group with a longer period steps
        at its period's start from X there (``carried``: its step's data) and at every base step
        takes the method's continuous extension; the others see its states as X holds them."""
        if self.xc_of(X).numel() == 0:
            return self.xc_of(X), carried
        data, off, new = [], 0, {}
        for g in self.groups:
            xc = g.xc_of(X)
            if g.every == 1:
                new[g] = g.integrator.step(g, t, xc, X, P, held)
                continue
            if phase % g.every == 0:
                # the base-step groups' states as it sees them: extrapolated along their rates at its start
                g.coupled = (t, [(o, o.xc_of(X), o.continuous_rhs(t, o.xc_of(X), X, P, held))
                                 for o in self.groups if o is not g and o.every == 1])
                mine = g.integrator.macro(g, t, xc, X, P, held)
                g.coupled = None
            else:
                mine = carried[off: off + g.data_size]
            data.append(mine)
            off += g.data_size
            new[g] = g.integrator.dense(g, mine, (phase % g.every + 1) / g.every)
        carried = ca.vertcat(*data) if data else ca.MX(0, 1)
        if len(self.groups) == 1:
            return new[self.groups[0]], carried
        parts = {}
        for g, x1 in new.items():
            off = 0
            for p in g.blocks:
                n = self.lay.xc[p].stop - self.lay.xc[p].start
                parts[p], off = x1[off: off + n], off + n
        return ca.vertcat(*[parts[p] for p in self.lay.cont if p in parts and parts[p].numel()]), carried

    def continuous_step_functions(self) -> list[ca.Function]:
        """(t, X, P, sig, C) -> [continuous states at t + h; C at t + h] for each base step of the
        multirate groups' common period (one function without them): non-continuous outputs from
        sig, C what the groups carry between base steps (systems.stepwise runs them in turn)."""
        lay = self.lay
        t = ca.MX.sym("t")
        X = ca.MX.sym("X", lay.X.size)
        P = ca.MX.sym("P", lay.P.size)
        S = ca.MX.sym("sig", lay.sig.size)
        C = ca.MX.sym("C", self.carried_size)
        held = {p: S[lay.block_sig[p]] for p in self.plan.order if p not in lay.cont}
        period = math.lcm(*(g.every for g in self.groups)) if self.groups else 1
        fns = []
        for phase in range(period):
            xc1, C1 = self.integrate(t, X, P, held, phase, C)
            fns.append(maybe_expand(ca.Function(f"cont_step_{phase}", [t, X, P, S, C], [ca.vertcat(xc1, C1)]),
                                    self.method))
        return fns


class Group:
    """One rate group as its integrator sees the stepper (systems.integrators.Stepper): its blocks'
    states, its step ``h`` (``every`` base steps). ``whole``: every continuous block, one method."""

    def __init__(self, st: Stepper, blocks: list[str], integrator: Integrator, every: int, whole: bool) -> None:
        self.st, self.blocks, self.integrator, self.every, self.whole = st, blocks, integrator, every, whole
        self.h = st.h * every
        lay = st.lay
        self.size = sum(lay.xc[p].stop - lay.xc[p].start for p in blocks)
        self.data_size = integrator.carries(self.size) if every > 1 else 0
        self.kinematic_pairs = _kinematic_pairs(lay, blocks) if integrator.kinematic_pairs else []
        self.coupled: tuple[Any, list[tuple[Group, Any, Any]]] | None = None

    def continuous_rhs(self, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any],
                       frozen: dict[str, Any] | None = None, modes: dict[str, Any] | None = None) -> Any:
        return self.st.continuous_rhs(t, xc, X, P, held, frozen, modes, group=self)

    def exact_step(self, t: Any, xc: Any, X: Any, P: Any, held: dict[str, Any]) -> Any:
        return self.st.exact_step(t, xc, X, P, held, self)

    def xc_of(self, X: Any) -> Any:
        if self.whole:
            return self.st.xc_of(X)
        parts = [X[self.st.lay.xc[p]] for p in self.blocks if self.st.lay.xc[p].stop > self.st.lay.xc[p].start]
        return ca.vertcat(*parts) if parts else ca.MX(0, 1)


def _check_modes_take_the_step(spec: MethodSpec, rate: Any, blocks: list[Any]) -> None:
    """A block with modes (a stick test) in a longer-period group must read its step from the run
    (``from_run="step"``): one that has the base step built in (an acausal network's friction) would
    test sticking over the wrong interval."""
    for blk in blocks:
        if blk.model is not None and blk.model.modes is not None and not _run_step_entries(blk):
            raise ModelError(f"method '{spec}': block {blk.name} in group '{rate}' switches modes with the base "
                             "step built in (no from_run=\"step\" parameter); integrate it at the base step")


def _run_step_entries(block: Any) -> list[int]:
    """Indices in a block's parameter vector of its ``from_run="step"`` parameters."""
    layout = block.model.p_layout.slices
    return [i for prm in block.parameters if prm.from_run == "step" for i in range(layout[prm.name].start,
                                                                                   layout[prm.name].stop)]


def _kinematic_pairs(lay: RunLayout, blocks: list[str]) -> list[tuple[int, int]]:
    """(i, j) in the continuous-state vector of ``blocks`` where d x_i/dt is exactly the state x_j (an
    angle and its speed, a position and its velocity): the pairs semi-implicit Euler updates in order."""
    pairs, off = [], 0
    for path in blocks:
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
    return common_subexpressions(f.expand()) if expandable(method) else f


def common_subexpressions(f: ca.Function) -> ca.Function:
    """The same SX function with every subexpression that occurs more than once computed once
    (CasADi's cse). The blocks build the same quantities independently (the arm's kinematics in
    its dynamics, the Cartesian law and the contact; every RK4 stage's parameter terms): on the
    collision flagship 44,570 -> 30,265 instructions per hyperperiod, sin and cos 428 -> 73 each.
    It merges only identical operations on identical operands, so every value keeps its bits."""
    ins = f.sx_in()
    outs = ca.cse(f.call(ins))
    return ca.Function(f.name(), ins, outs, f.name_in(), f.name_out())
