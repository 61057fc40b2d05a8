"""Random problem generators for the reference of ``reference_hqp.py`` (all take a seeded
``numpy.random.Generator``): equality stacks, torque-limit-like hard rows, mixed hierarchies,
infeasible hard rows and slowly varying sequences, each a :class:`Problem` (or its parts).

Imported by ``reference_hqp`` under the same names (``R.random_mixed_problem``, ``R.Problem``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

INF = np.inf


@dataclass
class Problem:
    n: int
    levels: list  # of (A, lo, hi)
    hard: tuple | None = None
    tags: set = field(default_factory=set)
    seed: object = None

    def describe(self) -> str:
        """Full data, copy-pasteable into a reproducer."""
        np_opts = dict(precision=17, max_line_width=200, threshold=100000)
        out = [f"# seed={self.seed!r} n={self.n} tags={sorted(self.tags)}",
               "import numpy as np", "inf = np.inf", "levels = ["]
        for A, lo, hi in self.levels:
            out.append(f"  (np.array({np.array2string(A, separator=', ', **np_opts)}),")
            out.append(f"   np.array({np.array2string(lo, separator=', ', **np_opts)}),")
            out.append(f"   np.array({np.array2string(hi, separator=', ', **np_opts)})),")
        out.append("]")
        if self.hard is None:
            out.append("hard = None")
        else:
            A, lo, hi = self.hard
            out.append(f"hard = (np.array({np.array2string(A, separator=', ', **np_opts)}),")
            out.append(f"        np.array({np.array2string(lo, separator=', ', **np_opts)}),")
            out.append(f"        np.array({np.array2string(hi, separator=', ', **np_opts)}))")
        return "\n".join(out)


def _pick_n(rng):
    return 7 if rng.random() < 0.6 else int(rng.integers(3, 11))


def random_equality_stack(rng, n=None, consistent=True, max_tries=200):
    """Equality-only stack (Js, xds, n). ``consistent``: all levels jointly satisfiable
    (targets J x0). Includes duplicated rows, linear combinations of rows of the same or a
    higher level, and stacks with more rows than n (the excess redundant). Rejection-sampled
    so that every non-zero singular value of J_k N_{k-1} is >= 1e-3 ||J_k||."""
    from reference_hqp import _pinv_abs  # (imported here: reference_hqp imports this module)

    for _ in range(max_tries):
        nn = n or _pick_n(rng)
        K = int(rng.integers(1, 6))
        Js = []
        for k in range(K):
            m = int(rng.integers(1, nn + 1))
            J = rng.normal(size=(m, nn))
            for i in range(m):
                u = rng.random()
                prev = np.vstack(Js + [J[:i]]) if (Js or i) else None
                if prev is not None and prev.shape[0] and u < 0.15:
                    J[i] = prev[rng.integers(prev.shape[0])] * rng.choice([1.0, -2.0, 0.5])
                elif prev is not None and prev.shape[0] >= 2 and u < 0.25:
                    c = rng.normal(size=2)
                    idx = rng.choice(prev.shape[0], 2, replace=False)
                    J[i] = c @ prev[idx]
            Js.append(J)
        x0 = rng.normal(size=nn)
        xds = [J @ x0 for J in Js]
        if not consistent:
            for k in range(K):
                if rng.random() < 0.6:
                    xds[k] = xds[k] + rng.normal(size=xds[k].shape)
        # conditioning check of the recursion
        N = np.eye(nn)
        ok = True
        for J in Js:
            JN = J @ N
            s = np.linalg.svd(JN, compute_uv=False)
            sc = max(1.0, np.linalg.norm(J, 2))
            if np.any((s > 1e-10 * sc) & (s < 1e-3 * sc)):
                ok = False
                break
            N = N - _pinv_abs(JN, 1e-10 * sc) @ JN
        if ok:
            return Js, xds, nn
    raise RuntimeError("could not draw a well-conditioned equality stack")


def _random_row_bounds(rng, v0, kind):
    if kind == "eq":
        t = v0 + rng.choice([0.0, 0.0, 0.3, 1.0]) * rng.normal()
        return t, t
    if kind == "box":
        c = v0 + 0.7 * rng.normal()
        h = rng.uniform(0.05, 1.0)
        return c - h, c + h
    if kind == "lower":
        return v0 + 0.7 * rng.normal(), INF
    if kind == "upper":
        return -INF, v0 + 0.7 * rng.normal()
    return -INF, INF  # free


def random_hard(rng, n, with_equality=None):
    """Feasible torque-limit-like hard rows: -tau <= M x + h <= tau (M SPD), optionally a box
    on x and one equality row through a feasible point."""
    B = rng.normal(size=(n, n))
    M = B @ B.T / n + 0.5 * np.eye(n)
    h = 0.5 * rng.normal(size=n)
    tau = np.abs(h) + rng.uniform(0.3, 3.0, size=n)
    A, lo, hi = [M], [-tau - h], [tau - h]
    if rng.random() < 0.3:
        xmax = rng.uniform(0.5, 3.0, size=n)
        A.append(np.eye(n)), lo.append(-xmax), hi.append(xmax)
    if with_equality is None:
        with_equality = rng.random() < 0.2
    if with_equality:
        # x_f: a point strictly inside the inequality rows (x = 0 is, by construction)
        d = rng.normal(size=n)
        Af, lf, hf = np.vstack(A), np.concatenate(lo), np.concatenate(hi)
        t = 1.0
        while np.any(Af @ (t * d) < lf) or np.any(Af @ (t * d) > hf):
            t *= 0.5
        a = rng.normal(size=n)
        A.append(a[None]), lo.append(np.array([a @ (t * d)])), hi.append(np.array([a @ (t * d)]))
    return np.vstack(A), np.concatenate(lo), np.concatenate(hi)


def random_mixed_problem(rng, n=None, K=None, seed=None, hard=None):
    """A mixed hierarchy of 2-5 levels (see module doc / test report for the mix).

    Tags: hard, determined (a level of rank n early), full_rank_last, dup (duplicated row),
    lincomb (row dependent on rows of the same level), redundant (copy of a higher row, same
    or looser bounds), conflict (higher row direction with contradicting bounds), all_free,
    near_dependent (a higher row plus a 1e-9..1e-6 perturbation: ill-conditioned on purpose).
    """
    n = n or _pick_n(rng)
    K = K or int(rng.integers(2, 6))
    x0 = rng.normal(size=n)
    tags = set()
    if hard is None:
        hard = rng.random() < 0.35
    hard_t = random_hard(rng, n) if hard else None
    if hard_t is not None:
        tags.add("hard")
    determined_at = int(rng.integers(0, min(2, K - 1))) if rng.random() < 0.15 else None
    full_rank_last = rng.random() < 0.35
    levels = []
    higher = []  # rows of higher levels: (a, lo, hi)
    kinds = ["eq", "box", "lower", "upper", "free"]
    pk = [0.35, 0.3, 0.15, 0.15, 0.05]
    for k in range(K):
        rows = []
        if k == determined_at:
            tags.add("determined")
            for _ in range(n + int(rng.integers(0, 2))):
                a = rng.normal(size=n)
                rows.append((a, *_random_row_bounds(rng, a @ x0, "eq")))
        elif k == K - 1 and full_rank_last:
            tags.add("full_rank_last")
            for _ in range(n):
                a = rng.normal(size=n)
                rows.append((a, *_random_row_bounds(rng, a @ x0, "eq")))
        elif rng.random() < 0.05:
            tags.add("all_free")
            for _ in range(int(rng.integers(1, 4))):
                rows.append((rng.normal(size=n), -INF, INF))
        else:
            for _ in range(int(rng.integers(1, n + 1))):
                a = rng.normal(size=n) * np.exp(rng.uniform(-1, 1))
                kind = kinds[rng.choice(5, p=pk)]
                rows.append((a, *_random_row_bounds(rng, a @ x0, kind)))
            if rng.random() < 0.25:
                tags.add("dup")
                a, l, u = rows[rng.integers(len(rows))]
                if rng.random() < 0.5:
                    rows.append((a.copy(), l, u))
                else:
                    sh = rng.normal()
                    rows.append((a.copy(), l + sh, u + sh))
            if len(rows) >= 2 and rng.random() < 0.2:
                tags.add("lincomb")
                i, j = rng.choice(len(rows), 2, replace=False)
                c = rng.normal(size=2)
                a = c[0] * rows[i][0] + c[1] * rows[j][0]
                rows.append((a, *_random_row_bounds(rng, a @ x0, kinds[rng.choice(4)])))
            if higher and rng.random() < 0.25:
                tags.add("redundant")
                a, l, u = higher[rng.integers(len(higher))]
                s = rng.choice([1.0, -1.5])
                lo_, hi_ = (s * l, s * u) if s > 0 else (s * u, s * l)
                if rng.random() < 0.5 and lo_ != hi_:
                    lo_, hi_ = lo_ - 0.5, hi_ + 0.5
                rows.append((s * a, lo_, hi_))
            if higher and rng.random() < 0.06:
                # nearly (not exactly) dependent on a higher row: deliberately ill-conditioned
                tags.add("near_dependent")
                a, l, u = higher[rng.integers(len(higher))]
                a2 = a + 10.0 ** rng.uniform(-9, -6) * rng.normal(size=n)
                rows.append((a2, *_random_row_bounds(rng, a2 @ x0, "eq")))
            if higher and rng.random() < 0.3:
                tags.add("conflict")
                a, l, u = higher[rng.integers(len(higher))]
                if l == u:
                    t = l + rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 2.0)
                    rows.append((a.copy(), t, t))
                elif np.isfinite(u):
                    rows.append((a.copy(), u + rng.uniform(0.5, 2.0), INF))
                else:
                    rows.append((a.copy(), -INF, l - rng.uniform(0.5, 2.0)))
        order = rng.permutation(len(rows))
        A = np.array([rows[i][0] for i in order]).reshape(len(rows), n)
        lo = np.array([rows[i][1] for i in order], dtype=float)
        hi = np.array([rows[i][2] for i in order], dtype=float)
        levels.append((A, lo, hi))
        higher += [(A[i], lo[i], hi[i]) for i in range(len(rows))
                   if np.isfinite(lo[i]) or np.isfinite(hi[i])]
    return Problem(n, levels, hard_t, tags, seed)


def random_infeasible_hard(rng, n):
    """Hard rows that admit no point (with a clear gap), structure hidden by a random
    orthogonal change of coordinates and row scaling."""
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    kind = int(rng.integers(0, 5))
    e = np.eye(n)
    if kind == 0:  # same direction, two different equalities
        A = np.array([e[0], e[0]])
        lo = hi = np.array([0.0, 1.0])
        lo, hi = lo.copy(), hi.copy()
    elif kind == 1:  # a x >= 1 and a x <= -1
        A = np.array([e[0], e[0]])
        lo, hi = np.array([1.0, -INF]), np.array([INF, -1.0])
    elif kind == 2:  # triangle: x0 >= 1, x1 >= 1, x0 + x1 <= 1
        A = np.array([e[0], e[1], e[0] + e[1]]) if n >= 2 else np.array([e[0], -e[0]])
        lo = np.array([1.0, 1.0, -INF]) if n >= 2 else np.array([1.0, 1.0])
        hi = np.array([INF, INF, 1.0]) if n >= 2 else np.array([INF, INF])
    elif kind == 3:  # torque/box limits plus an unreachable equality
        A = np.vstack([np.eye(n), e[:1] + 0.1 * e[-1:]])
        lo = np.concatenate([-np.ones(n), [5.0]])
        hi = np.concatenate([np.ones(n), [5.0]])
    else:  # n+1 random equalities, inconsistent
        A = rng.normal(size=(n + 1, n))
        lo = rng.normal(size=n + 1) * 3
        hi = lo.copy()
    A = A @ Q.T
    s = np.exp(rng.uniform(-0.5, 0.5, size=A.shape[0]))
    return A * s[:, None], lo * s, hi * s


def random_sequence(rng, steps=200, amp_A=0.02, amp_b=0.05, n=7, K=None, hard=None, seed=None):
    """``steps`` problems of one fixed shape varying slowly along a smooth path: every matrix
    entry moves by up to ``amp_A`` (relative to the row norm) and every finite bound by up to
    ``amp_b`` (bounds of a row move together, so equalities stay equalities and intervals keep
    their width). ``amp_b`` ~ 0.5-1 changes the active sets (rows switch between satisfied
    and violated, hard rows saturate and release) several times along the path. The hard
    rows (torque-like, no equality) move by at most 0.25 and stay feasible."""
    base = random_mixed_problem(rng, n=n, K=K, hard=False, seed=seed)
    if hard is None:
        hard = rng.random() < 0.5
    if hard:  # torque-like limits without an equality row: x = 0 stays strictly feasible
        base.hard = random_hard(rng, n, with_equality=False)
        base.tags.add("hard")
    trip = list(base.levels) + ([base.hard] if base.hard is not None else [])
    paths = []
    for A, lo, hi in trip:
        m = A.shape[0]
        D = rng.normal(size=A.shape) * np.linalg.norm(A, axis=1, keepdims=True) / np.sqrt(n)
        paths.append((D, rng.uniform(0, 2 * np.pi, size=(m, 1)), rng.uniform(0.5, 2.0, size=(m, 1)),
                      rng.uniform(0, 2 * np.pi, size=m), rng.uniform(0.5, 2.0, size=m)))
    out = []
    for t in range(steps):
        s = t / steps
        cur = []
        for (A, lo, hi), (D, phA, fA, phb, fb) in zip(trip, paths):
            At = A + amp_A * np.sin(2 * np.pi * fA * s + phA) * D
            sh = amp_b * np.sin(2 * np.pi * fb * s + phb)
            if base.hard is not None and A is base.hard[0]:
                sh = sh * min(1.0, 0.25 / max(amp_b, 1e-300))  # hard margin is >= 0.3
            cur.append((At, lo + sh, hi + sh))  # ±inf stay infinite
        lv, hd = (cur[:-1], cur[-1]) if base.hard is not None else (cur, None)
        out.append(Problem(n, lv, hd, set(base.tags), (seed, t)))
    return out
