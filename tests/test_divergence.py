"""Tests of divroute.divergence: fast fields and matrices against a plain per-term reference."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pytest

from divroute.divergence import (
    NAMES,
    FieldEvaluator,
    custom,
    distance_matrix,
    get_divergence,
    naive_distance,
)
from divroute.errors import ParameterError

TINY = 1e-300  # the coordinate floor of divroute.coordinates (COORD_FLOOR)
FIELD_RTOL = 1e-5  # float32 fields, relative to the largest finite value of the field


# ---- the data: coordinate matrices like the solver's ---------------------------------------


@dataclass
class CoordinateSet:
    Phi: np.ndarray  # (k, n), rows on the simplex
    interior: np.ndarray  # row indices, all coordinates clearly positive
    boundary: np.ndarray  # box-basis boundary vertices: a single 1, zeros elsewhere
    pair: np.ndarray  # corner-like vertices: two adjacent non-zeros
    tiny: np.ndarray  # interior rows with some coordinates at the floor 1e-300
    tiny_zero: np.ndarray  # floor values and exact zeros in one row


def make_coordinates(n: int, *, seed: int, k: int = 20_000) -> CoordinateSet:
    rng = np.random.default_rng(seed)
    # Dirichlet rows with a mix of concentrations: spread-out and peaked coordinate vectors.
    alpha = rng.choice([0.3, 1.0, 3.0], size=(k, 1))
    interior = rng.gamma(np.broadcast_to(alpha, (k, n)))
    interior /= interior.sum(axis=1, keepdims=True)

    boundary = np.eye(n)

    m = 2 * n
    j = rng.integers(0, n, size=m)
    w = rng.uniform(0.05, 0.95, size=m)
    pair = np.zeros((m, n))
    pair[np.arange(m), j] = w
    pair[np.arange(m), (j + 1) % n] = 1.0 - w

    def floored(count, with_zero):
        R = rng.dirichlet(np.ones(n), size=count)
        mask = rng.random((count, n)) < 0.3
        mask[:, 0] = True  # column 0 always at the floor: shared tiny coordinates
        mask[:, -1] = False
        R[mask] = TINY
        if with_zero:
            R[:, n // 2] = 0.0
        return R / R.sum(axis=1, keepdims=True)

    tiny = floored(60, False)
    tiny_zero = floored(30, True)

    blocks = [interior, boundary, pair, tiny, tiny_zero]
    starts = np.cumsum([0] + [len(b) for b in blocks])
    idx = [np.arange(a, b) for a, b in zip(starts[:-1], starts[1:], strict=True)]
    return CoordinateSet(np.vstack(blocks), *idx)


@pytest.fixture(scope="module", params=[5, 30], ids=lambda n: f"n{n}")
def coords(request):
    return make_coordinates(request.param, seed=100 + request.param)


def targets(C: CoordinateSet) -> dict[str, np.ndarray]:
    P = C.Phi
    # Interior targets whose coordinates are not tiny: Dirichlet rows with min > 1e-3.
    good = C.interior[P[C.interior].min(axis=1) > 1e-3]
    return {
        "interior-a": P[good[0]],
        "interior-b": P[good[1]],
        "boundary": P[C.boundary[1]],
        "pair": P[C.pair[0]],
        "tiny": P[C.tiny[0]],
        "tiny-zero": P[C.tiny_zero[0]],
    }


# ---- the plain reference --------------------------------------------------------------------
#
# d_f(y, z) = sum_j y_j f(z_j / y_j) with the module's zero conventions, written out per term:
#   y_j > 0, z_j > 0 : y_j f(z_j / y_j)
#   y_j > 0, z_j = 0 : y_j f(0)
#   y_j = 0, z_j > 0 : z_j f*(0),  f*(0) = lim_{t->inf} f(t) / t
#   y_j = 0, z_j = 0 : 0
# The values of f(0) and f*(0) are worked out here by hand, not read from the module.


def _chi2_term(yj, z):
    # y f(z/y) with f(x) = (x - 1)^2 (Pearson), rearranged so z/y ~ 1e300 cannot overflow.
    # Pearson's f differs from the module's x^2 - 1 by 2(x - 1), which sums to zero on the
    # simplex, so the totals agree although the single terms do not.
    return (z - yj) ** 2 / yj


REFERENCE = {
    # name: (term for y_j > 0 and z_j > 0, f(0), f*(0))
    "kl": (lambda yj, z: yj * -np.log(z / yj), np.inf, 0.0),
    "rkl": (lambda yj, z: yj * ((z / yj) * np.log(z / yj)), 0.0, np.inf),
    "hellinger": (lambda yj, z: yj * 2.0 * (1.0 - np.sqrt(z / yj)), 2.0, 0.0),
    "chi2": (_chi2_term, 1.0, np.inf),
    # (sqrt(x) - 1)^2: f(0) = 1, f(t)/t -> 1.
    "custom-sqrt": (lambda yj, z: yj * (np.sqrt(z / yj) - 1.0) ** 2, 1.0, 1.0),
    # x log x - x + 1: f(0) = 1 (the limit), f(t)/t -> +inf.
    "custom-xlogx": (
        lambda yj, z: yj * ((z / yj) * np.log(z / yj) - z / yj + 1.0),
        1.0,
        np.inf,
    ),
}

DIVERGENCES = ["kl", "rkl", "hellinger", "chi2", "l2", "custom-sqrt", "custom-xlogx"]


def spec(name):
    """What the module is given for a test divergence name."""
    if name == "custom-sqrt":
        # f*(0) = 1 is passed: the default estimate f(1e12) / 1e12 is off by 2e-6 here
        # (tested on its own in test_custom_accepts_convex_and_finds_limits).
        return custom(lambda x: (np.sqrt(x) - 1.0) ** 2, name=name, fstar0=1.0)
    if name == "custom-xlogx":
        # 0 log 0 evaluates to nan, so f(0) = 1 is passed explicitly.
        return custom(lambda x: x * np.log(x) - x + 1.0, name=name, f0=1.0)
    return name


def reference_distance(name, y, Z, segment_lengths=None):
    """Plain loop over the coordinates j, vectorised over the rows of Z only."""
    y = np.asarray(y, dtype=np.float64)
    Z = np.asarray(Z, dtype=np.float64)
    out = np.zeros(len(Z))
    n = len(y)
    if name == "l2":
        s = np.ones(n) if segment_lengths is None else np.asarray(segment_lengths, float)
        w = s / s.sum()
        for j in range(n):
            out += (Z[:, j] - y[j]) ** 2 / w[j]
        return out
    term, f0, fstar0 = REFERENCE[name]
    for j in range(n):
        z = Z[:, j]
        pos = z > 0
        t = np.zeros(len(Z))
        if y[j] > 0:
            t[pos] = term(y[j], z[pos])
            t[~pos] = y[j] * f0
        else:
            t[pos] = z[pos] * fstar0
        out += t
    return out


def assert_field_close(d, ref, *, rowwise=False):
    """Same infinities; finite values within FIELD_RTOL of the largest finite value
    (or, with ``rowwise``, of ``1 + |ref|`` for every row)."""
    assert d.shape == ref.shape and d.dtype == np.float64
    assert not np.any(np.isnan(d))
    assert not np.any(np.isneginf(d))
    np.testing.assert_array_equal(np.isinf(d), np.isinf(ref))
    fin = np.isfinite(ref)
    if not fin.any():
        return
    err = np.abs(d[fin] - ref[fin])
    if rowwise:
        tol = FIELD_RTOL * (1.0 + np.abs(ref[fin]))
    else:
        tol = np.full(err.shape, FIELD_RTOL * np.abs(ref[fin]).max())
    worst = int(np.argmax(err - tol))
    assert np.all(err <= tol), (
        f"row {np.flatnonzero(fin)[worst]}: field {d[fin][worst]!r}, reference "
        f"{ref[fin][worst]!r}, tolerance {tol[worst]:.3g}"
    )


# ---- FieldEvaluator against the reference ---------------------------------------------------


@pytest.mark.parametrize("name", DIVERGENCES)
def test_field_matches_reference(coords, name):
    fe = FieldEvaluator(coords.Phi, spec(name))
    for label, y in targets(coords).items():
        ref = reference_distance(name, y, coords.Phi)
        d = fe.field(y)
        try:
            assert_field_close(d, ref)
        except AssertionError as exc:
            raise AssertionError(f"target {label}: {exc}") from None


@pytest.mark.parametrize("name", DIVERGENCES)
def test_field_matches_reference_row_by_row(coords, name):
    # Stricter than the global tolerance: every finite row to 1e-5 (1 + |d|).
    fe = FieldEvaluator(coords.Phi, spec(name))
    for label, y in targets(coords).items():
        ref = reference_distance(name, y, coords.Phi)
        try:
            assert_field_close(fe.field(y), ref, rowwise=True)
        except AssertionError as exc:
            raise AssertionError(f"target {label}: {exc}") from None


def test_chi2_field_with_floor_level_target_coordinate():
    # Vertices far from segment 0 all have phi_0 at the floor, the target among them.
    rng = np.random.default_rng(7)
    rows = rng.dirichlet(np.ones(5), size=2000)
    rows[:, 0] = TINY
    rows /= rows.sum(axis=1, keepdims=True)
    y = rows[0]
    ref = reference_distance("chi2", y, rows)
    assert np.all(np.isfinite(ref)) and ref.max() < 1e6
    d = FieldEvaluator(rows, "chi2").field(y)
    assert np.all(d >= -FIELD_RTOL)  # d_f >= f(1) = 0 (property 3 of section 3)
    assert_field_close(d, ref)


def test_field_raises_no_floating_point_errors(coords):
    # Even with numpy set to raise, nothing in the module's own code path trips.  Underflow
    # (1e-300 -> float32 0) is silent under numpy's defaults and harmless here, so allowed.
    ts = targets(coords)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(divide="raise", over="raise", invalid="raise", under="ignore"):
            for name in DIVERGENCES:
                fe = FieldEvaluator(coords.Phi, spec(name))
                for y in ts.values():
                    fe.field(y)
                naive_distance(spec(name), ts["tiny-zero"], coords.Phi[:500])
                distance_matrix(spec(name), coords.Phi[:50], coords.Phi[-200:])


def test_kl_is_infinite_exactly_at_rows_with_a_zero(coords):
    P = coords.Phi
    has_zero = (P == 0).any(axis=1)
    assert has_zero[coords.boundary].all() and has_zero[coords.pair].all()
    fe = FieldEvaluator(P, "kl")
    for label in ("interior-a", "interior-b", "tiny"):
        y = targets(coords)[label]
        assert np.all(y > 0)
        d = fe.field(y)
        np.testing.assert_array_equal(np.isposinf(d), has_zero)
        np.testing.assert_array_equal(np.isposinf(naive_distance("kl", y, P)), has_zero)
        # Floor-level coordinates keep the distance finite (log(1e-300) = -690.8).
        assert np.all(np.isfinite(d[coords.tiny]))


def test_field_l2_with_segment_lengths(coords):
    P = coords.Phi
    n = P.shape[1]
    s = np.random.default_rng(3).uniform(0.1, 2.0, n)
    fe = FieldEvaluator(P, "l2", segment_lengths=s)
    for y in targets(coords).values():
        ref = reference_distance("l2", y, P, segment_lengths=s)
        assert_field_close(fe.field(y), ref)
        np.testing.assert_allclose(
            naive_distance("l2", y, P, segment_lengths=s), ref, rtol=1e-12, atol=1e-14
        )
    # The weights matter: equal weights give a different field.
    y = targets(coords)["interior-a"]
    assert not np.allclose(FieldEvaluator(P, "l2").field(y), fe.field(y), rtol=1e-3)


def test_field_checks_target_length(coords):
    fe = FieldEvaluator(coords.Phi, "kl")
    with pytest.raises(ParameterError, match="length"):
        fe.field(np.full(coords.Phi.shape[1] + 1, 1.0 / (coords.Phi.shape[1] + 1)))


# ---- distance_matrix ------------------------------------------------------------------------


def _rows(C, rng):
    pick = lambda idx, m: C.Phi[rng.choice(idx, size=min(m, len(idx)), replace=False)]  # noqa: E731
    Y_pos = np.vstack([pick(C.interior, 30), pick(C.tiny, 5)])
    Y_zero = np.vstack([pick(C.boundary, 3), pick(C.pair, 4), pick(C.tiny_zero, 4)])
    Z = np.vstack(
        [
            pick(C.interior, 200),
            C.Phi[C.boundary],
            pick(C.pair, 8),
            pick(C.tiny, 20),
            pick(C.tiny_zero, 10),
        ]
    )
    return Y_pos, Y_zero, Z


@pytest.mark.parametrize("name", DIVERGENCES)
def test_distance_matrix_matches_naive_row_by_row(coords, name):
    Y_pos, Y_zero, Z = _rows(coords, np.random.default_rng(11))
    for Y in (Y_pos, Y_zero):  # all-positive targets take the fast paths; the rest do not
        D = distance_matrix(spec(name), Y, Z)
        assert D.shape == (len(Y), len(Z))
        for a, y in enumerate(Y):
            row = naive_distance(spec(name), y, Z)
            np.testing.assert_array_equal(np.isinf(D[a]), np.isinf(row))
            fin = np.isfinite(row)
            scale = 1.0 + np.abs(row[fin]).max(initial=0.0)
            np.testing.assert_allclose(D[a][fin], row[fin], rtol=1e-9, atol=1e-12 * scale)
            # And the naive formula is the plain reference.
            ref = reference_distance(name, y, Z)
            np.testing.assert_array_equal(np.isinf(ref), np.isinf(row))
            np.testing.assert_allclose(row[fin], ref[fin], rtol=1e-9, atol=1e-12 * scale)


def test_chi2_naive_distance_with_floor_level_target():
    y = np.array([TINY, 1.0 - TINY])
    Z = np.array([[0.5, 0.5], [0.25, 0.75]])
    ref = reference_distance("chi2", y, Z)
    assert np.all(np.isfinite(ref))
    np.testing.assert_allclose(distance_matrix("chi2", y[None], Z)[0], ref, rtol=1e-12)
    np.testing.assert_allclose(naive_distance("chi2", y, Z), ref, rtol=1e-12)
    # A target with a zero as well takes the field's elementwise (naive) path.
    y0 = np.array([TINY, 0.0, 1.0 - TINY])
    Z0 = np.array([[0.5, 0.0, 0.5], [1.0, 0.0, 0.0]])
    ref0 = reference_distance("chi2", y0, Z0)
    assert np.all(np.isfinite(ref0))
    np.testing.assert_allclose(FieldEvaluator(Z0, "chi2").field(y0), ref0, rtol=1e-6)


def test_distance_matrix_keeps_argument_order(coords):
    rng = np.random.default_rng(5)
    P = coords.Phi
    Y = P[rng.choice(coords.interior, 40, replace=False)]
    Z = P[rng.choice(coords.interior, 25, replace=False)]
    D = distance_matrix("kl", Y, Z)
    assert D.shape == (40, 25)
    for a, b in [(0, 0), (3, 17), (39, 24), (12, 5)]:
        # D[a, b] = d(Y[a], Z[b]) = sum_j Y[a, j] log(Y[a, j] / Z[b, j])
        expected = float(np.sum(Y[a] * np.log(Y[a] / Z[b])))
        assert D[a, b] == pytest.approx(expected, rel=1e-12)
    S = distance_matrix("kl", Y)  # Z defaults to Y
    np.testing.assert_allclose(np.diag(S), 0.0, atol=1e-12)
    asym = np.abs(S - S.T).max()
    assert asym > 1e-2 * np.abs(S).max(), "KL is not symmetric; D must not be either"
    np.testing.assert_allclose(S, distance_matrix("kl", Y, Y), rtol=0, atol=0)
    # Square matrices (Z omitted) of every divergence keep the order as well.
    for name in DIVERGENCES:
        S = distance_matrix(spec(name), Y)
        for a in (0, 7, 39):
            np.testing.assert_allclose(
                S[a], naive_distance(spec(name), Y[a], Y), rtol=1e-9, atol=1e-12
            )
    # Positive control: Hellinger is symmetric on the simplex, so there D == D.T.
    H = distance_matrix("hellinger", Y)
    np.testing.assert_allclose(H, H.T, rtol=1e-10, atol=1e-13)


# ---- Definition 1 and the properties of section 3 -------------------------------------------


@pytest.mark.parametrize("name", DIVERGENCES)
def test_identity_and_positivity(coords, name):
    rng = np.random.default_rng(21)
    P = coords.Phi
    sample = np.concatenate(
        [
            rng.choice(coords.interior, 50, replace=False),
            coords.boundary,
            coords.pair[:5],
            coords.tiny[:10],
            coords.tiny_zero[:5],
        ]
    )
    for i in sample:
        # d_f(y, y) = sum_j y_j f(1) = 0 exactly in double precision.
        assert naive_distance(spec(name), P[i], P[i : i + 1])[0] == 0.0
    # d_f(y, z) > 0 for z != y, both for far-apart and for nearly equal interior rows.
    Y = P[rng.choice(coords.interior, 60, replace=False)]
    Zfar = P[rng.choice(coords.interior, 60, replace=False)]
    U = rng.dirichlet(np.ones(P.shape[1]), size=60)
    for eps in (None, 1e-3):
        Z = Zfar if eps is None else (1 - eps) * Y + eps * U
        for y, z in zip(Y, Z, strict=True):
            assert not np.array_equal(y, z)
            assert naive_distance(spec(name), y, z[None])[0] > 0.0


def test_duality_kl_and_reverse_kl(coords):
    # Property 2: d_f(p, q) = d_{f*}(q, p); for f = -log x, f*(x) = x log x.
    rng = np.random.default_rng(8)
    P = coords.Phi
    A = P[np.concatenate([rng.choice(coords.interior, 30), coords.tiny[:5], coords.pair[:3]])]
    B = P[np.concatenate([rng.choice(coords.interior, 30), coords.boundary, coords.tiny[5:8]])]
    for p in A:
        kl = naive_distance("kl", p, B)
        rkl = np.array([naive_distance("rkl", q, p[None])[0] for q in B])
        np.testing.assert_array_equal(np.isinf(kl), np.isinf(rkl))
        assert np.isinf(kl).any() and np.isfinite(kl).any()
        fin = np.isfinite(kl)
        np.testing.assert_allclose(kl[fin], rkl[fin], rtol=1e-10, atol=1e-13)
    # The same through the matrix form: D_kl(A, B) = D_rkl(B, A)^T.
    Apos = A[(A > 0).all(axis=1)]
    Bpos = B[(B > 0).all(axis=1)]
    np.testing.assert_allclose(
        distance_matrix("kl", Apos, Bpos), distance_matrix("rkl", Bpos, Apos).T, rtol=1e-9
    )


@pytest.mark.parametrize(
    "name, f",
    [
        ("chi2", lambda x: x * x - 1.0),
        ("hellinger", lambda x: 2.0 * (1.0 - np.sqrt(x))),
        ("kl", lambda x: -np.log(x)),
    ],
)
def test_duality_with_custom_dual(coords, name, f):
    # f* (x) = x f(1/x) given to custom(): d_f(p, q) = d_{f*}(q, p) on interior rows.
    dual = custom(lambda x: x * f(1.0 / x), name=f"{name}*")
    rng = np.random.default_rng(9)
    P = coords.Phi
    A = P[rng.choice(coords.interior, 20, replace=False)]
    B = P[rng.choice(coords.interior, 20, replace=False)]
    D = distance_matrix(name, A, B)
    Dstar = distance_matrix(dual, B, A)
    np.testing.assert_allclose(D, Dstar.T, rtol=1e-9, atol=1e-12)
    # The dual is a different divergence (chi2 and KL are not self-dual).
    if name != "hellinger":
        assert not np.allclose(D, distance_matrix(dual, A, B), rtol=1e-3)


@pytest.mark.parametrize("name", ["hellinger", "custom-sqrt"])
def test_disjoint_supports_reach_f0_plus_fstar0(name):
    # Property 3: d_f <= f(0) + f*(0), with equality for disjoint supports (two boundary
    # vertices of different segments).  Both f here have f(0) + f*(0) = 2.
    E = np.eye(4)
    D = distance_matrix(spec(name), E)
    off = ~np.eye(4, dtype=bool)
    np.testing.assert_allclose(D[off], 2.0, rtol=1e-5)
    C = make_coordinates(4, seed=2, k=500)
    Dall = distance_matrix(spec(name), C.Phi[:50], C.Phi)
    assert np.all(Dall >= -1e-12) and np.all(Dall <= 2.0 + 1e-5)


# ---- custom() and get_divergence() ----------------------------------------------------------


@pytest.mark.parametrize(
    "f",
    [
        lambda x: np.sin(x - 1.0),
        lambda x: 1.0 - x * x,
        lambda x: np.log(x),
        lambda x: x - 1.0,  # convex but not strictly
        lambda x: np.abs(x - 1.0),  # convex but not strictly
    ],
    ids=["sin(x-1)", "1-x^2", "log", "linear", "abs"],
)
def test_custom_rejects_non_strictly_convex(f):
    assert f(np.array([1.0]))[0] == 0.0
    with pytest.raises(ParameterError, match="strictly convex"):
        custom(f)
    with pytest.raises(ParameterError, match="strictly convex"):
        get_divergence(f)
    custom(f, check=False)  # the probe is what rejects it


@pytest.mark.parametrize(
    "f",
    [lambda x: x * x, lambda x: np.sin(x), lambda x: -np.log(x) + 0.5],
    ids=["x^2", "sin", "-log+1/2"],
)
def test_custom_rejects_f1_nonzero(f):
    with pytest.raises(ParameterError, match=r"f\(1\) = 0"):
        custom(f)


def test_custom_rejects_non_callable_and_failing_f():
    with pytest.raises(ParameterError):
        custom(3.0)

    def broken(x):
        raise RuntimeError("boom")

    with pytest.raises(ParameterError, match="boom"):
        custom(broken)


@pytest.mark.parametrize(
    "f, f0, fstar0",
    [
        (lambda x: (np.sqrt(x) - 1.0) ** 2, 1.0, 1.0),
        (lambda x: -np.log(x), np.inf, 0.0),
        (lambda x: 1.0 / x - x, np.inf, -1.0),
        (lambda x: (x - 1.0) ** 2, 1.0, np.inf),
    ],
    ids=["sqrt", "-log", "1/x-x", "(x-1)^2"],
)
def test_custom_accepts_convex_and_finds_limits(f, f0, fstar0):
    d = custom(f)
    assert d.f0 == f0
    if np.isinf(fstar0):
        assert d.fstar0 == fstar0
    else:
        # Estimated from f(1e12) / 1e12, so off by O(1e-6) for (sqrt(x) - 1)^2.
        assert d.fstar0 == pytest.approx(fstar0, rel=1e-5, abs=1e-9)


def test_get_divergence_names():
    with pytest.raises(ParameterError) as info:
        get_divergence("nope")
    msg = str(info.value)
    assert "'nope'" in msg
    for name in ("kl", "rkl", "hellinger", "chi2", "l2"):
        assert name in msg
    assert isinstance(info.value, ValueError)
    assert set(NAMES) == {"kl", "rkl", "hellinger", "chi2", "l2"}
    for name in NAMES:
        d = get_divergence(name)
        assert d.name == name
        assert get_divergence(name.upper()) is d
        assert get_divergence(d) is d
    assert get_divergence("kullback-leibler") is get_divergence("kl")
    assert get_divergence("chi-squared") is get_divergence("chi2")
    assert get_divergence(lambda x: -np.log(x)).name == "custom"


@pytest.mark.parametrize("name", ["kl", "chi2"])
def test_field_evaluator_shared_by_threads(name):
    # No output buffer on the evaluator: threads computing fields at once (the product
    # releases the GIL) each get their own, equal to the sequential ones bit for bit.
    import threading

    rng = np.random.default_rng(5)
    Phi = rng.dirichlet(np.ones(12), size=60_000)
    fe = FieldEvaluator(Phi, name)
    targets = Phi[rng.choice(len(Phi), 16, replace=False)]
    expect = [fe.field(y) for y in targets]
    wrong = []

    def work(k):
        for _ in range(20):
            for i in range(k, len(targets), 4):
                if not np.array_equal(fe.field(targets[i]), expect[i]):
                    wrong.append(i)

    import sys

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)  # switch threads often: a shared buffer fails ~10 % here
    try:
        threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    finally:
        sys.setswitchinterval(interval)
    assert wrong == []
