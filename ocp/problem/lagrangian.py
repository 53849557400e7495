"""The Hessian of the NLP's Lagrangian, assembled from the Hessians of its point functions.

Every nonlinear constraint group of the transcription is one SX function of a point (an
interval, a control point, a node) mapped over the points, and its arguments are linear in the
decision vector w (slices and reshapes of w, scaled by parameters). The Lagrangian's Hessian is
then, per mapped call with outputs Y = F(a_1..a_N) and a = D w,

    d2/dw2 (mu . Y) = D^T blockdiag(d2/da_k2 (mu_k . F(a_k))) D,

where mu = d(lam . g)/dY are the multipliers that reach the call's outputs (g is affine in
them). The point Hessians are small SX Hessians, mapped like the call. CasADi's own Hessian of
the MX graph instead differentiates the map forward over reverse in as many directions as the
Hessian has colours, which made it 0.25 s of the 0.4 s that ``nlpsol`` took to set up the
interpreted NLP (issue 13, goal 2; results/bench/nlp_serialize.md).

``PointCalls`` records the calls while the rows are built; for the Hessian, a symbol takes the
place of each call's output in the rows (``graph_substitute``), so that mu is a plain gradient.
The rows themselves stay the graph they were (the expanded NLP is the same, to the bit).
Where a group does not have this form (a row nonlinear in a call's outputs or in w outside a
call, an argument nonlinear in w), ``hessian`` returns None and CasADi's Hessian is used.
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
    symbols: list  # MX symbols of the outputs' shapes (``PointCalls.hessian``)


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

    def hessian(self, w: ca.MX, p: ca.MX, f: ca.MX, g: ca.MX) -> ca.Function | None:
        """The Lagrangian's Hessian as ``nlpsol``'s ``hess_lag`` (x, p, lam_f, lam_g) ->
        triu(H); None where the rows ``g`` lack the form of the module docstring."""
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
        outs = [o for call in self.calls for o in call.outputs]
        syms = [s for call in self.calls for s in call.symbols]
        # g with a symbol in place of each call's output: the rows' own dependence on them
        lag_g = ca.dot(lam_g, ca.graph_substitute([g], outs, syms)[0] if outs else g)
        if ca.depends_on(ca.gradient(lag_g, w), w):
            log.info("block Hessian: rows nonlinear in w outside their point functions")
            return None
        hess = lam_f * ca.hessian(f, w)[0]
        for call in self.calls:
            mu = [ca.gradient(lag_g, s) for s in call.symbols]  # (lam, p) only, if g is
            if any(ca.depends_on(m, v) for m in mu for v in [w, *syms]):  # affine in them
                log.info("block Hessian: rows nonlinear in the outputs of %s", call.fn.name())
                return None
            part = _call_hessian(call, mu, w)
            if part is None:
                log.info("block Hessian: %s has an argument nonlinear in w", call.fn.name())
                return None
            if part.nnz():
                hess = hess + part
        return ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [ca.triu(hess)],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])


def _call_hessian(call: _Call, mu: list, w: ca.MX) -> ca.MX | None:
    """D^T blockdiag(H_k) D for one call (None: an argument is nonlinear in w)."""
    fn, n = call.fn, call.count
    wdep = [i for i, a in enumerate(call.args) if ca.depends_on(a, w)]
    if not wdep:
        return ca.MX(w.numel(), w.numel())
    ins = [ca.SX.sym(f"a{i}", fn.sparsity_in(i)) for i in range(fn.n_in())]
    mus = [ca.SX.sym(f"mu{o}", fn.size1_out(o), fn.size2_out(o)) for o in range(fn.n_out())]
    res = fn(*ins)
    res = [res] if isinstance(res, ca.SX) else list(res)
    x = ca.vertcat(*[ca.vec(ins[i]) for i in wdep])
    point = ca.Function(f"{fn.name()}_hess", ins + mus,
                        [ca.hessian(sum(ca.dot(m, r) for m, r in zip(mus, res)), x)[0]])
    blocks = (point.map(n) if n > 1 else point)(*call.args, *mu)
    na = x.numel()
    bd = ca.diagcat(*ca.horzsplit(blocks, na)) if n > 1 else blocks
    cols = []
    for i in wdep:
        a, r, c = call.args[i], fn.size1_in(i), fn.size2_in(i)
        if a.size2() == c and n > 1:  # one value for all points
            a = ca.repmat(a, 1, n)
        cols.append(ca.reshape(a, r * c, n))
    a_stack = ca.vec(ca.vertcat(*cols))  # point by point, like the blocks
    d = ca.jacobian(a_stack, w)
    if ca.depends_on(d, w):
        return None
    return ca.mtimes(d.T, ca.mtimes(bd, d))
