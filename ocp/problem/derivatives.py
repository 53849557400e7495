"""The NLP's constraint Jacobian and Lagrangian Hessian, assembled from its point functions'.

Every nonlinear constraint group of the transcription is one SX function F of a point (an
interval, a control point, a node) mapped over the points, and its arguments are linear in the
decision vector w (slices and reshapes of w, scaled by parameters). With the rows g affine in
the calls' outputs Y = F(a_1..a_N), a = D w:

    dg/dw = dg/dw|_Y + sum over calls of dg/dY . blockdiag(dF/da (a_k)) . D
    d2/dw2 (lam . g) = sum over calls of D^T blockdiag(d2/da2 (mu_k . F(a_k))) D

where mu = d(lam . g)/dY are the multipliers that reach a call's outputs (the objective's
Hessian is added). The point derivatives are small SX functions, mapped like the call.
CasADi's own derivatives of the MX graph differentiate the maps in as many directions as the
matrices have colours: on the paper job that was 0.3 s of the 0.4 s ``nlpsol`` took to set up
the interpreted NLP, and the Jacobian evaluated in 25 ms against 5 ms assembled (issue 13,
goal 2; results/bench/nlp_serialize.md).

``PointCalls`` records the calls while the rows are built. For the derivatives a symbol takes
the place of each call's output in the rows (``graph_substitute``); the rows themselves stay
the graph they were (the expanded NLP is the same, to the bit). Where the rows lack this form
(a row nonlinear in a call's outputs or in w outside a call, an argument nonlinear in w),
``derivatives`` returns None and CasADi's own are used.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import casadi as ca

log = logging.getLogger(__name__)


@dataclass
class _Call:
    fn: ca.Function
    count: int
    args: list  # MX, one per input of fn: a single point's shape or `count` of them side by side
    outputs: list  # MX: the call's outputs, all points side by side
    symbols: list  # MX symbols of the outputs' shapes, standing for them in the derivatives


class PointCalls:
    """The mapped point-function calls of one NLP (see the module docstring)."""

    def __init__(self):
        self.calls: list[_Call] = []

    def __call__(self, fn: ca.Function, count: int, *args) -> list:
        """``fn.map(count)(*args)``'s outputs (a list), recorded."""
        args = [ca.MX(a) for a in args]
        res = (fn.map(count) if count > 1 else fn)(*args)
        res = [res] if isinstance(res, ca.MX) else list(res)
        syms = [ca.MX.sym(f"{fn.name()}_{len(self.calls)}_{o}", r.sparsity())
                for o, r in enumerate(res)]
        self.calls.append(_Call(fn, count, args, res, syms))
        return res

    def derivatives(self, w: ca.MX, p: ca.MX, f: ca.MX, g: ca.MX) -> dict | None:
        """``nlpsol`` options ``jac_g`` ((x, p) -> (g, dg/dx)) and ``hess_lag`` ((x, p, lam_f,
        lam_g) -> triu(H)) for the NLP (x = w, f, g); None where the rows lack the form of the
        module docstring."""
        outs = [o for call in self.calls for o in call.outputs]
        syms = [s for call in self.calls for s in call.symbols]
        g_sym = ca.graph_substitute([g], outs, syms)[0] if outs else g
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
        lag = ca.dot(lam_g, g_sym)
        if ca.depends_on(ca.gradient(lag, w), w):
            log.info("block derivatives: rows nonlinear in w outside their point functions")
            return None
        jac = ca.jacobian(g_sym, w)
        hess = lam_f * ca.hessian(f, w)[0]
        for call in self.calls:
            mu = [ca.gradient(lag, s) for s in call.symbols]  # (lam, p) only, if g is
            if any(ca.depends_on(m, v) for m in mu for v in [w, *syms]):  # affine in them
                log.info("block derivatives: rows nonlinear in the outputs of %s",
                         call.fn.name())
                return None
            point = _PointDerivatives.of(call, w)
            if point is None:
                log.info("block derivatives: %s has an argument nonlinear in w", call.fn.name())
                return None
            if point.empty:
                continue
            for o, s in enumerate(call.symbols):
                jac = jac + ca.mtimes(ca.jacobian(g_sym, s), point.jacobian(o))
            hess = hess + point.hessian(mu)
        return {"jac_g": ca.Function("nlp_jac_g", [w, p], [g, jac], ["x", "p"],
                                     ["g", "jac_g_x"]),
                "hess_lag": ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [ca.triu(hess)],
                                        ["x", "p", "lam_f", "lam_g"],
                                        ["triu_hess_gamma_x_x"])}


@dataclass
class _PointDerivatives:
    """One call's point functions and the matrix D of its arguments (a = D w)."""

    call: _Call
    x: ca.SX  # a point's arguments that depend on w, stacked
    ins: list  # SX symbols of all of a point's inputs
    res: list  # SX: a point's outputs
    d: ca.MX | None  # (points x len(x), len(w)); None: no argument depends on w
    empty: bool

    @classmethod
    def of(cls, call: _Call, w: ca.MX):
        """None if an argument is nonlinear in w."""
        fn, n = call.fn, call.count
        wdep = [i for i, a in enumerate(call.args) if ca.depends_on(a, w)]
        ins = [ca.SX.sym(f"a{i}", fn.sparsity_in(i)) for i in range(fn.n_in())]
        res = fn(*ins)
        res = [res] if isinstance(res, ca.SX) else list(res)
        x = ca.vertcat(*[ca.vec(ins[i]) for i in wdep])
        if not wdep:
            return cls(call, x, ins, res, None, True)
        cols = []
        for i in wdep:
            a, r, c = call.args[i], fn.size1_in(i), fn.size2_in(i)
            if a.size2() == c and n > 1:  # one value for all points
                a = ca.repmat(a, 1, n)
            cols.append(ca.reshape(a, r * c, n))
        d = ca.jacobian(ca.vec(ca.vertcat(*cols)), w)  # point by point, like the blocks
        if ca.depends_on(d, w):
            return None
        return cls(call, x, ins, res, d, False)

    def _blocks(self, name: str, expr: ca.SX, extra: list, extra_args: list) -> ca.MX:
        """blockdiag over the points of ``expr`` (a function of one point's inputs)."""
        n, cols = self.call.count, expr.size2()
        point = ca.Function(f"{self.call.fn.name()}_{name}", self.ins + extra, [expr])
        blocks = (point.map(n) if n > 1 else point)(*self.call.args, *extra_args)
        return ca.diagcat(*ca.horzsplit(blocks, cols)) if n > 1 else blocks

    def jacobian(self, out: int) -> ca.MX:
        """d vec(output ``out``)/dw: vec of a side-by-side output is point by point."""
        pj = ca.jacobian(ca.vec(self.res[out]), self.x)
        return ca.mtimes(self._blocks(f"jac{out}", pj, [], []), self.d)

    def hessian(self, mu: list) -> ca.MX:
        """D^T blockdiag(d2/da2 (mu_k . F(a_k))) D, ``mu`` per output (side by side)."""
        fn = self.call.fn
        mus = [ca.SX.sym(f"mu{o}", fn.size1_out(o), fn.size2_out(o)) for o in range(fn.n_out())]
        ph = ca.hessian(sum(ca.dot(m, r) for m, r in zip(mus, self.res)), self.x)[0]
        return ca.mtimes(self.d.T, ca.mtimes(self._blocks("hess", ph, mus, mu), self.d))
