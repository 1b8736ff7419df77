"""formulations.centroidal: the closed form against exact series and RK4, derivatives against finite
differences, the CD-MPC stage against a direct simulation."""

from __future__ import annotations

import math
from fractions import Fraction

import casadi as ca
import numpy as np
import pytest

from formulations import centroidal as cd

MASS = 57.3
G = np.array(cd.GRAVITY)
RNG_SEED = 20240


# ---------------------------------------------------------------------------------------------
# numeric references (numpy only, independent of the module)
# ---------------------------------------------------------------------------------------------


def exact_series(x: float, offset: int, derivative: bool = False) -> float:
    """Σ_k x^k/(2k+offset)! (or its x-derivative Σ_k k x^(k-1)/(2k+offset)!) in exact rational arithmetic."""
    xf, total, k = Fraction(x), Fraction(0), 0
    coeff, power = Fraction(1, math.factorial(offset)), Fraction(1)  # 1/(2k+offset)!, x^(k-1) or x^k
    if derivative:
        k, coeff = 1, coeff / ((offset + 1) * (offset + 2))
    while True:
        term = (k if derivative else 1) * coeff * power
        total += term
        if k > 2 and abs(term) < Fraction(1, 10**40) * abs(total):
            return float(total)
        k += 1
        coeff, power = coeff / ((2 * k + offset - 1) * (2 * k + offset)), power * xf


def centroidal_rhs(z: np.ndarray, contacts: list[tuple], mass: float) -> np.ndarray:
    """d/dt (p, v, L) of the original equations, batched: z (B, 9), contacts of (λ (B,), r, η, p_l (B, 3))."""
    p, v = z[:, 0:3], z[:, 3:6]
    acc, dL = np.broadcast_to(G, p.shape).copy(), np.zeros_like(p)
    for lam, r, eta, pl in contacts:
        f = mass * lam[:, None] ** 2 * (p - (pl + r))
        acc += f / mass
        dL += eta + np.cross(pl - p, f)
    return np.hstack([v, acc, dL])


def affine_map(rhs, z0: np.ndarray):
    """(A, b) with rhs(z) = A z + b, batched, from evaluations of rhs at 0 and the unit vectors (the
    centroidal ODE with held contacts is affine); integrating A z + b is integrating rhs, only faster."""
    batch, n = z0.shape
    b = rhs(np.zeros_like(z0))
    A = np.stack([rhs(np.tile(np.eye(n)[j], (batch, 1))) - b for j in range(n)], axis=2)
    return A, b


def rk4(rhs, z0: np.ndarray, duration: np.ndarray, steps: int) -> np.ndarray:
    """Fixed-step RK4 over per-row durations."""
    A, b = affine_map(rhs, z0)
    h, z = (duration / steps)[:, None], z0.copy()

    def f(y: np.ndarray) -> np.ndarray:
        return np.einsum("bij,bj->bi", A, y) + b

    for _ in range(steps):
        k1 = f(z)
        k2 = f(z + 0.5 * h * k1)
        k3 = f(z + 0.5 * h * k2)
        k4 = f(z + h * k3)
        z = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return z


def rk4_richardson(rhs, z0: np.ndarray, duration: np.ndarray, steps: int = 1000) -> np.ndarray:
    """RK4 at n and 2n steps, Richardson-extrapolated (error O(h^5)): ~1e-13 relative here."""
    return (16.0 * rk4(rhs, z0, duration, 2 * steps) - rk4(rhs, z0, duration, steps)) / 15.0


def np_exp(w: np.ndarray) -> np.ndarray:
    """Rodrigues' formula from axis and angle."""
    theta = np.linalg.norm(w)
    if theta == 0.0:
        return np.eye(3)
    k = w / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def np_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector through the unit quaternion (Shepperd's method)."""
    tr = np.trace(R)
    i = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if i == 0:
        w = 0.5 * math.sqrt(1 + tr)
        q = np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)])
    else:
        a, b, c = i - 1, i % 3, (i + 1) % 3
        qa = 0.5 * math.sqrt(1 + 2 * R[a, a] - tr)
        q = np.zeros(4)
        q[0], q[1 + a] = (R[c, b] - R[b, c]) / (4 * qa), qa
        q[1 + b], q[1 + c] = (R[b, a] + R[a, b]) / (4 * qa), (R[c, a] + R[a, c]) / (4 * qa)
    q *= np.sign(q[0]) or 1.0
    s = np.linalg.norm(q[1:])
    return np.zeros(3) if s == 0 else 2 * math.atan2(s, q[0]) * q[1:] / s


def random_contacts(rng: np.random.Generator, batch: int, n: int, lam_range: tuple[float, float]) -> list[tuple]:
    """n batched random contacts: feet near the ground, r on the ground plane, realistic η."""
    out = []
    for _ in range(n):
        lam = rng.uniform(*lam_range, batch)
        r = np.column_stack([rng.uniform(-0.05, 0.05, (batch, 2)), np.zeros(batch)])
        eta = rng.uniform(-20, 20, (batch, 3))
        pl = np.column_stack([rng.uniform(-0.25, 0.25, (batch, 2)), rng.uniform(-0.02, 0.05, batch)])
        out.append((lam, r, eta, pl))
    return out


def random_start(rng: np.random.Generator, batch: int) -> np.ndarray:
    p0 = np.column_stack([rng.uniform(-0.1, 0.1, (batch, 2)), rng.uniform(0.8, 1.0, batch)])
    return np.hstack([p0, rng.uniform(-0.5, 0.5, (batch, 3)), rng.uniform(-5, 5, (batch, 3))])


def closed_form_batch(z0: np.ndarray, tau: np.ndarray, contacts: list[tuple]) -> np.ndarray:
    out = []
    for b in range(len(tau)):
        cs = [cd.Contact(lam[b], r[b], eta[b], pl[b]) for lam, r, eta, pl in contacts]
        s = cd.centroidal_prediction(z0[b, 0:3], z0[b, 3:6], z0[b, 6:9], tau[b], cs, MASS)
        out.append(np.concatenate([np.asarray(e).ravel() for e in s]))
    return np.array(out)


def rel_err(a: np.ndarray, b: np.ndarray, floor: float) -> np.ndarray:
    return np.linalg.norm(a - b, axis=-1) / np.maximum(np.linalg.norm(b, axis=-1), floor)


def central_jacobian(f, z: np.ndarray, rel_step: float = 1e-5) -> np.ndarray:
    """Central differences with steps h_j = rel_step · max(1, |z_j|) (error ~ h² f''' + ε f / h)."""
    cols = []
    for j in range(z.size):
        h = rel_step * max(1.0, abs(z[j]))
        e = np.zeros_like(z)
        e[j] = h
        cols.append((f(z + e) - f(z - e)) / (2 * h))
    return np.column_stack(cols)


def assert_jacobian_close(J: np.ndarray, J_fd: np.ndarray, z: np.ndarray, rtol: float = 1e-7) -> None:
    """Row-wise: |ΔJ_ij s_j| ≤ rtol max_j |J_ij s_j| with s_j = max(1, |z_j|) (per unit relative step).

    With h = 1e-5 the central difference errs by about h² |f'''|/6 ~ 1e-10 (λ̄τ)³ plus ε |f|/h ~ 1e-11
    (relative); measured ≤ 4e-10 here, so 1e-7 leaves a margin of 250 and still catches any wrong term.
    """
    assert np.all(np.isfinite(J))
    s = np.maximum(1.0, np.abs(z))
    Js, dJs = J * s, (J - J_fd) * s
    row_scale = np.maximum(np.abs(Js).max(axis=1, keepdims=True), 1e-12)
    assert np.abs(dJs / row_scale).max() <= rtol, np.abs(dJs / row_scale).max()


# ---------------------------------------------------------------------------------------------
# Part A: kernels
# ---------------------------------------------------------------------------------------------

X_GRID = np.unique(np.concatenate([
    np.linspace(0.0, 60.0, 241), cd.X_SWITCH * (1 + np.array([-1e-12, -1e-9, 0.0, 1e-9, 1e-12])), [1e-300, 1e-20, 1e-8],
]))


def _kernel_function() -> ca.Function:
    x = ca.SX.sym("x")
    c2, s3 = cd._cosh_c2(x), cd._sinh_s3(x)
    return ca.Function("k", [x], [c2, s3, ca.jacobian(c2, x), ca.jacobian(s3, x)])


def test_kernels_match_exact_series_to_full_precision():
    f = _kernel_function()
    worst = np.zeros(4)
    for x in X_GRID:
        got = [float(v) for v in f(x)]
        want = [exact_series(x, 2), exact_series(x, 3), exact_series(x, 2, True), exact_series(x, 3, True)]
        worst = np.maximum(worst, [abs(g / w - 1) for g, w in zip(got, want)])
    print(f"max rel error c2 {worst[0]:.1e} s3 {worst[1]:.1e} dc2/dx {worst[2]:.1e} ds3/dx {worst[3]:.1e}")
    assert worst[:2].max() < 2e-15
    assert worst[2:].max() < 1e-14


def test_kernels_are_continuous_across_the_switch():
    f = _kernel_function()
    below, above = f(cd.X_SWITCH * (1 - 1e-15)), f(cd.X_SWITCH * (1 + 1e-15))
    for a, b in zip(below, above):
        assert abs(float(a) / float(b) - 1) < 2e-15


def test_hyperbolic_kernels_against_closed_forms_and_flight_limit():
    mu, t = ca.SX.sym("mu"), ca.SX.sym("t")
    f = ca.Function("k", [mu, t], list(cd.hyperbolic_kernels(mu, t)))
    for lam, tau in [(0.5, 0.1), (3.3, 0.3), (3.3, 1.5), (4.7, 1.4), (0.02, 1.0)]:
        y = lam * tau
        want = [math.cosh(y), math.sinh(y) / lam, (math.cosh(y) - 1) / lam**2, (math.sinh(y) - y) / lam**3]
        got = [float(v) for v in f(lam**2, tau)]
        # the naive closed forms above lose up to ~ε/y² to cancellation: compare with that allowance
        assert np.allclose(got, want, rtol=1e-15 / min(y, 1) ** 2 * 10, atol=0)
    assert [float(v) for v in f(0.0, 0.7)] == [1.0, 0.7, 0.7**2 / 2, 0.7**3 / 6]


def test_kernel_derivatives_are_finite_at_zero():
    mu, t = ca.SX.sym("mu"), ca.SX.sym("t")
    k = ca.vertcat(*cd.hyperbolic_kernels(mu, t))
    z = ca.vertcat(mu, t)
    f = ca.Function("d", [mu, t], [ca.jacobian(k, z), ca.hessian(ca.sum1(k), z)[0]])
    J, H = (np.array(v) for v in f(0.0, 0.5))
    assert np.all(np.isfinite(J)) and np.all(np.isfinite(H))
    # d/dμ of (cosh, S, C, D) at μ = 0: t²/2, t³/6, t⁴/24, t⁵/120
    assert np.allclose(J[:, 0], [0.5**2 / 2, 0.5**3 / 6, 0.5**4 / 24, 0.5**5 / 120], rtol=1e-15)


# ---------------------------------------------------------------------------------------------
# Part A: closed-form prediction
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n_contacts, lam_range", [(0, (0, 0)), (1, (2.5, 4.0)), (2, (1.5, 3.0)), (3, (1.0, 2.5))],
                         ids=["flight", "single", "double", "three"])
def test_prediction_matches_rk4(n_contacts, lam_range):
    rng = np.random.default_rng(RNG_SEED + n_contacts)
    batch = 12
    z0, tau = random_start(rng, batch), rng.uniform(0.05, 1.5, batch)
    contacts = random_contacts(rng, batch, n_contacts, lam_range)
    want = rk4_richardson(lambda z: centroidal_rhs(z, contacts, MASS), z0, tau)
    got = closed_form_batch(z0, tau, contacts)
    errors = [rel_err(got[:, s], want[:, s], floor) for s, floor in
              [(slice(0, 3), 0.1), (slice(3, 6), 0.1), (slice(6, 9), 1.0)]]
    print(f"{n_contacts} contacts: max rel error p {errors[0].max():.1e} v {errors[1].max():.1e} "
          f"L {errors[2].max():.1e}")
    assert max(e.max() for e in errors) <= 1e-11  # the brief asks 1e-9; the RK4 reference is ~1e-13


def test_flight_is_exactly_ballistic():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        p0, v0, L0 = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        t = rng.uniform(0.05, 1.5)
        zero = cd.Contact(0.0, [0.03, -0.02, 0.0], [0.0, 0.0, 0.0], [0.1, 0.1, 0.0])
        for contacts in ([], [zero], [zero, zero]):
            s = cd.centroidal_prediction(p0, v0, L0, t, contacts, MASS)
            assert np.abs(np.asarray(s.p).ravel() - (p0 + v0 * t + G * t**2 / 2)).max() <= 1e-14
            assert np.abs(np.asarray(s.v).ravel() - (v0 + G * t)).max() <= 1e-14
            assert np.abs(np.asarray(s.L).ravel() - L0).max() <= 1e-14


def test_prediction_agrees_in_sx_mx_and_dm():
    rng = np.random.default_rng(RNG_SEED)
    z0, tau = random_start(rng, 1)[0], 0.6
    (lam, r, eta, pl), = random_contacts(rng, 1, 1, (2.5, 4.0))
    numeric = cd.centroidal_prediction(z0[:3], z0[3:6], z0[6:], tau, [cd.Contact(lam[0], r[0], eta[0], pl[0])], MASS)
    for sym in (ca.SX, ca.MX):
        z, t, q = sym.sym("z", 9), sym.sym("t"), sym.sym("q", 10)
        s = cd.centroidal_prediction(z[:3], z[3:6], z[6:], t, [cd.Contact(q[0], q[1:4], q[4:7], q[7:10])], MASS)
        f = ca.Function("f", [z, t, q], [ca.vertcat(*s)])
        got = np.array(f(z0, tau, np.concatenate([lam, r[0], eta[0], pl[0]]))).ravel()
        assert np.allclose(got, np.concatenate([np.asarray(e).ravel() for e in numeric]), rtol=1e-15, atol=1e-14)


def _prediction_function(n_contacts: int) -> ca.Function:
    """z = (p0, v0, L0, τ, per contact (λ, r (3), η (3), p_l (3))) -> (p, v, L) and its AD Jacobian."""
    z = ca.SX.sym("z", 10 + 10 * n_contacts)
    contacts = [cd.Contact(z[10 + 10 * i], z[11 + 10 * i:14 + 10 * i], z[14 + 10 * i:17 + 10 * i],
                           z[17 + 10 * i:20 + 10 * i]) for i in range(n_contacts)]
    out = ca.vertcat(*cd.centroidal_prediction(z[0:3], z[3:6], z[6:9], z[9], contacts, MASS))
    return ca.Function("pred", [z], [out, ca.jacobian(out, z)])


def _prediction_point(rng: np.random.Generator, n_contacts: int, lam: float | None, tau: float) -> np.ndarray:
    z = [random_start(rng, 1)[0], [tau]]
    for lam_l, r, eta, pl in random_contacts(rng, 1, n_contacts, (1.5, 3.5)):
        z.append([lam_l[0] if lam is None else lam, *r[0], *eta[0], *pl[0]])
    return np.concatenate(z)


def _lam_at_switch(n_contacts: int, tau: float) -> float:
    """Equal λ with μ τ² = X_SWITCH exactly."""
    return math.sqrt(cd.X_SWITCH / (n_contacts * tau**2))


@pytest.mark.parametrize("n_contacts, lam, tau", [
    (0, None, 0.7), (1, None, 0.4), (2, None, 1.2), (1, 0.0, 0.5), (2, 0.0, 0.9),
    (1, _lam_at_switch(1, 0.5), 0.5), (2, _lam_at_switch(2, 0.8), 0.8)],
    ids=["flight", "single", "double", "single-lambda0", "double-lambda0", "single-switch", "double-switch"])
def test_prediction_jacobian_matches_finite_differences(n_contacts, lam, tau):
    f = _prediction_function(n_contacts)
    z = _prediction_point(np.random.default_rng(RNG_SEED + 7 * n_contacts), n_contacts, lam, tau)
    J = np.array(f(z)[1])
    J_fd = central_jacobian(lambda zz: np.array(f(zz)[0]).ravel(), z)
    assert_jacobian_close(J, J_fd, z)


def test_prediction_jacobian_is_continuous_at_the_switch():
    f = _prediction_function(2)
    tau = 0.8
    lam = _lam_at_switch(2, tau)
    z = _prediction_point(np.random.default_rng(RNG_SEED), 2, lam, tau)
    below, above = z.copy(), z.copy()
    below[[10, 20]], above[[10, 20]] = lam * (1 - 1e-13), lam * (1 + 1e-13)
    Jb, Ja = np.array(f(below)[1]), np.array(f(above)[1])
    assert np.abs(Jb - Ja).max() <= 1e-11 * np.abs(Ja).max()


# ---------------------------------------------------------------------------------------------
# Part A: rotations
# ---------------------------------------------------------------------------------------------


def test_rotation_exp_and_log():
    rng = np.random.default_rng(RNG_SEED)
    w_sym = ca.SX.sym("w", 3)
    roundtrip = cd.rotation_log(cd.rotation_exp(w_sym))
    f = ca.Function("f", [w_sym], [cd.rotation_exp(w_sym), roundtrip, ca.jacobian(roundtrip, w_sym)])
    directions = rng.normal(size=(12, 3))
    for angle in [0.0, 1e-12, 1e-6, 0.05, 0.1, 0.0999, 0.1001, 1.0, 2.0, 2.0001, 3.0]:
        for d in directions:
            w = angle * d / np.linalg.norm(d)
            R, back, J = (np.array(v) for v in f(w))
            assert np.abs(R - np_exp(w)).max() < 1e-15
            assert np.abs(back.ravel() - w).max() < 1e-15 * max(1, angle / 0.1)
            assert np.abs(J - np.eye(3)).max() < 1e-13  # Log ∘ Exp = id, so its Jacobian is I
    R = np_exp(np.array([0.3, -1.2, 2.2]))
    assert np.allclose(np.array(cd.rotation_log(R)).ravel(), np_log(R), atol=1e-15)


def test_rotation_derivatives_finite_at_identity():
    w = ca.SX.sym("w", 3)
    Rm = ca.SX.sym("R", 3, 3)
    f = ca.Function("f", [w, Rm], [ca.jacobian(cd.rotation_exp(w), w), ca.jacobian(cd.rotation_log(Rm), Rm),
                                   ca.hessian(ca.sum1(cd.rotation_log(cd.rotation_exp(w))), w)[0]])
    for v in f(np.zeros(3), np.eye(3)):
        assert np.all(np.isfinite(np.array(v)))


# ---------------------------------------------------------------------------------------------
# Part B: CD-MPC model
# ---------------------------------------------------------------------------------------------

N_SUB = 6


@pytest.fixture(scope="module")
def models() -> cd.CDMPCModels:
    return cd.cd_mpc_models(MASS, n_substeps=N_SUB)


def random_stage(rng: np.random.Generator, contact: tuple[bool, bool], zero_rotation: bool = False,
                 charts: np.ndarray | None = None):
    """A realistic random (x, u, p) of one interval; zero_rotation: L = L̂ = η = r = 0 and base_rot = 0; charts
    (2, 3, 3) of the base rotation at the start and end (default the identity)."""
    x = np.zeros(cd.NX)
    x[cd.X["p"]] = [rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.85, 0.95)]
    x[cd.X["v"]], x[cd.X["L"]] = rng.uniform(-0.3, 0.3, 3), rng.uniform(-3, 3, 3)
    x[cd.X["t"]], x[cd.X["base_rot"]] = rng.uniform(0, 10), rng.uniform(-0.3, 0.3, 3)
    u = np.zeros(cd.NU)
    u[cd.U["tau"]] = rng.uniform(0.1, 0.8)
    n_stance = sum(contact)
    for i, side in enumerate(cd.FEET):
        x[cd.X[f"{side}_pos"]] = [rng.uniform(-0.05, 0.05), 0.1 * (1 - 2 * i) + rng.uniform(-0.02, 0.02), 0.0]
        x[cd.X[f"{side}_rpy"]] = [rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(-0.5, 0.5)]
        u[cd.U[f"{side}_lambda"]] = math.sqrt(9.8 / 0.9 / max(n_stance, 1)) * rng.uniform(0.9, 1.1)
        u[cd.U[f"{side}_r"]], u[cd.U[f"{side}_eta"]] = rng.uniform(-0.03, 0.03, 2), rng.uniform(-10, 10, 3)
        u[cd.U[f"{side}_vel"]], u[cd.U[f"{side}_omega"]] = rng.uniform(-0.5, 0.5, 3), rng.uniform(-1, 1, 3)
    a = rng.normal(size=(N_SUB, 3, 3))
    inertias = np.diag([8.0, 7.0, 2.0]) + 0.3 * (a + a.transpose(0, 2, 1))
    local = rng.uniform(-2, 2, (N_SUB, 3))
    if zero_rotation:
        x[cd.X["L"]] = x[cd.X["base_rot"]] = local[:] = 0.0
        for side in cd.FEET:
            u[cd.U[f"{side}_r"]] = u[cd.U[f"{side}_eta"]] = 0.0
    return x, u, cd.stage_parameters(contact, inertias, local, charts=charts), inertias, local


IDENTITY_CHARTS = np.array([np.eye(3), np.eye(3)])


def simulate_stage(x: np.ndarray, u: np.ndarray, contact, inertias, local, charts=IDENTITY_CHARTS) -> np.ndarray:
    """Direct simulation: RK4 of the centroidal ODE per sub-step, Euler-on-SO(3) base rotation from Exp(θ) C_0, its
    end as Log(R C_1ᵀ) (charts C_0, C_1)."""
    tau = u[cd.U["tau"]][0]
    contacts = []
    for c, side in zip(contact, cd.FEET):
        if c:
            r = np.append(u[cd.U[f"{side}_r"]], 0.0)[None]
            contacts.append((u[cd.U[f"{side}_lambda"]], r, u[cd.U[f"{side}_eta"]][None],
                             x[cd.X[f"{side}_pos"]][None]))
    z, R = x[0:9][None].copy(), np_exp(x[cd.X["base_rot"]]) @ charts[0]
    delta = tau / len(inertias)
    for inertia, lhat in zip(inertias, local):
        omega = np.linalg.solve(inertia, z[0, 6:9] - R @ lhat)
        R = np_exp(omega * delta) @ R
        z = rk4_richardson(lambda s: centroidal_rhs(s, contacts, MASS), z, np.array([delta]), steps=50)
    out = [z[0], [x[cd.X["t"]][0] + tau], np_log(R @ charts[1].T)]
    for c, side in zip(contact, cd.FEET):
        move = 0.0 if c else tau
        out += [x[cd.X[f"{side}_pos"]] + move * u[cd.U[f"{side}_vel"]],
                x[cd.X[f"{side}_rpy"]] + move * u[cd.U[f"{side}_omega"]]]
    return np.concatenate(out)


MODES = [(True, True), (True, False), (False, True), (False, False)]


def test_model_sizes(models):
    for mode in MODES:
        s = models.stage(mode)
        assert (s.nx, s.nu, s.npar, s.ny) == (25, 25, 2 + 12 * N_SUB + 18 + 13, 50)
        assert s.weights.shape == (50,) and s.u_bounds[0].shape == (25,)
    assert (models.terminal.nx, models.terminal.npar, models.terminal.ny) == (25, 0, 25)
    w = models.stage(MODES[0]).weights
    assert w[cd.X["p"]].tolist() == [10] * 3 and w[cd.NX + cd.U["left_r"].start] == 100
    assert models.terminal.weights.tolist() == w[:25].tolist()


@pytest.mark.parametrize("mode", MODES, ids=["double", "left", "right", "flight"])
def test_stage_dynamics_matches_direct_simulation(models, mode):
    rng = np.random.default_rng(RNG_SEED + MODES.index(mode))
    for _ in range(2):
        x, u, p, inertias, local = random_stage(rng, mode)
        got = np.array(models.dynamics(x, u, p)).ravel()
        want = simulate_stage(x, u, mode, inertias, local)
        err = np.abs(got - want) / np.maximum(np.abs(want), 1.0)
        assert err.max() <= 1e-11, (err.max(), int(err.argmax()))



def rz(angle: float) -> np.ndarray:
    """The rotation about the vertical by `angle` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("heading, turn", [(2.8, 0.4), (-3.0, -0.5), (3 * math.pi, 0.3)])
def test_charted_stage_matches_direct_simulation(models, heading, turn):
    """In charts far from the identity (tilted, headed past ±π and beyond a full turn, the end's turned from the
    start's), the stage is the direct simulation started at Exp(θ) C_0 and read in C_1, as closely as in the
    identity chart (1e-11)."""
    rng = np.random.default_rng(RNG_SEED + 21)
    start = rz(heading) @ np_exp(rng.uniform(-0.1, 0.1, 3))
    charts = np.array([start, rz(turn) @ start])
    for mode in MODES[:2]:
        x, u, p, inertias, local = random_stage(rng, mode, charts=charts)
        got = np.array(models.dynamics(x, u, p)).ravel()
        want = simulate_stage(x, u, mode, inertias, local, charts)
        err = np.abs(got - want) / np.maximum(np.abs(want), 1.0)
        assert err.max() <= 1e-11, (err.max(), int(err.argmax()))


def test_charts_change_the_coordinates_not_the_motion(models):
    """The identity chart is the model before the charts (θ the principal rotation vector, R = Exp(θ)); the same
    motion written in other charts gives the same x+ (to 1e-12: the closed form does not depend on the chart) and
    the same world rotation Exp(θ+) C_1 (1e-12)."""
    rng = np.random.default_rng(RNG_SEED + 22)
    for mode in MODES:
        x, u, p, inertias, local = random_stage(rng, mode)
        charts = np.array([np_exp(rng.normal(0.0, 0.6, 3)) for _ in range(2)])
        moved = x.copy()
        moved[cd.X["base_rot"]] = np_log(np_exp(x[cd.X["base_rot"]]) @ charts[0].T)
        assert np.linalg.norm(moved[cd.X["base_rot"]]) < 2.5  # well inside the chart
        plain = np.array(models.dynamics(x, u, p)).ravel()
        charted = np.array(models.dynamics(moved, u, cd.stage_parameters(mode, inertias, local, charts=charts))).ravel()
        rot = cd.X["base_rot"]
        others = np.ones(cd.NX, dtype=bool)
        others[rot] = False
        assert np.abs(charted[others] - plain[others]).max() <= 1e-12 * max(1.0, np.abs(plain).max())
        assert np.abs(np_exp(charted[rot]) @ charts[1] - np_exp(plain[rot])).max() <= 1e-12


def test_contact_consistency_is_structural(models):
    rng = np.random.default_rng(RNG_SEED)
    xs, us, ps = ca.SX.sym("x", cd.NX), ca.SX.sym("u", cd.NU), ca.SX.sym("p", models.stage(MODES[0]).npar)
    jac = ca.Function("J", [xs, us, ps], [ca.jacobian(models.dynamics(xs, us, ps), us)])
    for mode in MODES:
        x, u, p, *_ = random_stage(rng, mode)
        J = np.array(jac(x, u, p))
        lo, hi = models.stage(mode).u_bounds
        for c, side in zip(mode, cd.FEET):
            unused = ("vel", "omega") if c else ("lambda", "r", "eta")
            for name in unused:
                assert np.all(J[:, cd.U[f"{side}_{name}"]] == 0)  # no effect at all on x+
                assert np.all(lo[cd.U[f"{side}_{name}"]] == 0) and np.all(hi[cd.U[f"{side}_{name}"]] == 0)
            assert np.all(lo[cd.U[f"{side}_lambda"]] == 0)


@pytest.mark.parametrize("mode, zero_rotation", [((True, True), False), ((True, False), False),
                                                 ((False, False), False), ((True, True), True)],
                         ids=["double", "single", "flight", "identity-rotation"])
def test_stage_jacobians_match_finite_differences(models, mode, zero_rotation):
    x, u, p, *_ = random_stage(np.random.default_rng(RNG_SEED + 11), mode, zero_rotation)
    z0 = np.concatenate([x, u])
    xs, us = ca.SX.sym("x", cd.NX), ca.SX.sym("u", cd.NU)
    zs = ca.vertcat(xs, us)
    for fun in (models.dynamics, models.output):
        out = fun(xs, us, p)
        jac = ca.Function("J", [xs, us], [ca.jacobian(out, zs)])
        J = np.array(jac(x, u))
        J_fd = central_jacobian(lambda z, fun=fun: np.array(fun(z[:cd.NX], z[cd.NX:], p)).ravel(), z0)
        assert_jacobian_close(J, J_fd, z0)


def test_instruction_counts(models):
    counts = {"dynamics": models.dynamics.n_instructions(), "output": models.output.n_instructions()}
    xs, us, ps = ca.SX.sym("x", cd.NX), ca.SX.sym("u", cd.NU), ca.SX.sym("p", models.stage(MODES[0]).npar)
    counts["dynamics_jacobian"] = ca.Function(
        "J", [xs, us, ps], [ca.jacobian(models.dynamics(xs, us, ps), ca.vertcat(xs, us))]).n_instructions()
    print(f"CD-MPC instruction counts (n_substeps={N_SUB}): {counts}")
    assert counts["dynamics"] < 10_000 and counts["dynamics_jacobian"] < 60_000


# ---------------------------------------------------------------------------------------------
# Part B: references
# ---------------------------------------------------------------------------------------------


def standing_schedule(n: int = 4):
    """Standing still over both feet, then lifting the left foot for one interval and putting it back."""
    times = np.linspace(0.0, 0.4 * n, n + 1)
    com = np.tile([0.0, 0.0, 0.9], (n + 1, 1))
    feet = np.tile(np.array([[0.0, 0.1, 0.0], [0.0, -0.1, 0.0]]), (n + 1, 1, 1))
    rpy = np.zeros((n + 1, 2, 3))
    contact = np.ones((n, 2), dtype=bool)
    inertias = np.tile(np.diag([8.0, 7.0, 2.0]), (n, N_SUB, 1, 1))
    return times, com, np.zeros((n + 1, 3)), feet, rpy, contact, inertias, np.zeros((n, N_SUB, 3))


def test_static_stiffness():
    assert cd.static_stiffness(0.9, 1) == pytest.approx(math.sqrt(9.80665 / 0.9))
    assert 2 * cd.static_stiffness(0.9, 2) ** 2 == pytest.approx(9.80665 / 0.9)
    assert cd.static_stiffness(0.9, 0) == 0.0


def test_reference_of_standing_is_an_equilibrium(models):
    ref = cd.cd_mpc_reference(models, *standing_schedule())
    ocp = cd.cd_mpc_ocp(models, ref)
    assert ocp.N == 4 and len(ref.params[0]) == 2 + 12 * N_SUB + 18 + 13 and ref.refs[0].shape == (50,)
    assert np.abs(ocp.defects(ref.x_ref, ref.u_ref)).max() < 1e-12
    assert ocp.cost(ref.x_ref, ref.u_ref) < 1e-20
    assert ref.u_ref[0, cd.U["left_lambda"]][0] == pytest.approx(math.sqrt(9.80665 / (2 * 0.9)))


def turning_schedule(n: int = 15, total: float = 3 * math.pi):
    """Standing on both feet while the base turns by `total` [rad] about the vertical at a constant rate, as a
    robot whose limbs counter-rotate: L̂ = −I ω (I diagonal, so in base axes too) keeps L = 0, the reference's,
    and with constant ω the sub-steps' Euler on SO(3) is exact: the reference is a trajectory of the model. Returns
    the schedule of `standing_schedule` with its rotations, and the headings ψ_k [rad]."""
    times, com, _, feet, rpy, contact, inertias, local = standing_schedule(n)
    heading = total * np.arange(n + 1) / n
    rate = total / times[-1]
    local[..., 2] = -inertias[0, 0, 2, 2] * rate
    return (times, com, np.array([rz(a) for a in heading]), feet, rpy, contact, inertias, local), heading


def test_a_reference_turning_3pi_is_a_trajectory_in_its_charts(models):
    """3π in 15 key frames: the principal rotation vector jumps by ~2π at each cut, the charts' coordinates stay
    within π/2 and give back the reference's rotations; the model maps each chart to the next (defects 1e-12)."""
    schedule, heading = turning_schedule()
    ref = cd.cd_mpc_reference(models, *schedule)
    theta = ref.x_ref[:, cd.X["base_rot"]]
    assert np.abs(theta).max() <= 0.5 * math.pi + 1e-12
    assert np.abs(cd.chart_rotations(theta, ref.charts) - schedule[2]).max() < 1e-14
    principal = cd.cd_mpc_reference(models, *schedule, charts=np.tile(np.eye(3), (16, 1, 1)))
    assert np.abs(np.diff(principal.x_ref[:, cd.X["base_rot"].stop - 1])).max() > 1.5 * math.pi
    ocp = cd.cd_mpc_ocp(models, ref)
    assert np.abs(ocp.defects(ref.x_ref, ref.u_ref)).max() < 1e-12
    assert ocp.cost(ref.x_ref, ref.u_ref) < 1e-20


@pytest.mark.parametrize("solver", ["ddp", "cddp"])
def test_the_solution_of_a_3pi_turn_tracks_it(models, solver):
    """From a guess 0.2 rad off in every key frame's base rotation and 5 % off in its inputs, the solver finds the
    turning reference (its optimum, cost 0): the planned world rotations at all 16 key frames are the reference's
    within 1e-6 rad, across the cut at ±π and the charts' half turns."""
    from hmpc.solvers import make_solver

    schedule, heading = turning_schedule()
    ref = cd.cd_mpc_reference(models, *schedule)
    ocp = cd.cd_mpc_ocp(models, ref)
    rng = np.random.default_rng(RNG_SEED + 23)
    xs, us = ref.x_ref.copy(), ref.u_ref * (1.0 + 0.05 * rng.uniform(-1, 1, ref.u_ref.shape))
    xs[1:, cd.X["base_rot"]] += rng.uniform(-0.2, 0.2, (len(xs) - 1, 3))
    sol = make_solver(ocp, solver).solve(xs, us, max_iter=50, tol=1e-12)
    planned = cd.chart_rotations(sol.xs[:, cd.X["base_rot"]], ref.charts)
    errors = [np.linalg.norm(np_log(r @ rz(a).T)) for r, a in zip(planned, heading)]
    assert max(errors) < 1e-6, errors


def test_reference_of_a_step(models):
    times, com, rot, feet, rpy, contact, inertias, local = standing_schedule()
    feet[2:, 0, 0] += 0.2  # the left foot steps 0.2 m forward during interval 1
    rpy[2:, 0, 2] = 0.3
    contact[1, 0] = False
    ref = cd.cd_mpc_reference(models, times, com, rot, feet, rpy, contact, inertias, local)
    u1 = ref.u_ref[1]
    assert ref.contacts[1] == (False, True) and u1[cd.U["left_lambda"]][0] == 0.0
    assert u1[cd.U["right_lambda"]][0] == pytest.approx(math.sqrt(9.80665 / 0.9))
    assert np.allclose(u1[cd.U["left_vel"]], [0.5, 0, 0]) and np.allclose(u1[cd.U["left_omega"]], [0, 0, 0.75])
    assert np.all(ref.u_ref[[0, 2, 3]][:, cd.U["left_vel"]] == 0)
    ocp = cd.cd_mpc_ocp(models, ref)
    xs = ocp.rollout(ref.u_ref)
    assert np.allclose(xs[:, cd.X["left_pos"]], ref.x_ref[:, cd.X["left_pos"]], atol=1e-14)
    assert ocp.stages[1] is models.stage((False, True))


def test_timing_adaptation_keeps_the_least_duration():
    """A reference whose key times ask interval 1 to last a fifth of its 0.4 s, weighted 100x: unbounded, the
    optimum shortens it below half; with the duration row (τ_min = half of it) the augmented-Lagrangian DDP and
    Ipopt (the row as a constraint) both stop at τ_min, on the same optimum."""
    from hmpc.solvers import make_solver

    weights = {**cd.TABLE_1B_WEIGHTS, "time": 100.0}
    schedule = standing_schedule()
    solutions = {}
    for rows in (False, True):
        models = cd.cd_mpc_models(MASS, n_substeps=N_SUB, weights=weights, duration_constraints=rows)
        ref = cd.cd_mpc_reference(models, *schedule, min_duration_ratio=0.5)
        for k in range(2, len(ref.refs)):  # key frames 2.. wanted 0.32 s earlier
            ref.refs[k][cd.X["t"]] -= 0.32 / models.x_scale[cd.X["t"]]
        ocp = cd.cd_mpc_ocp(models, ref)
        for name in ("cddp", "ipopt") if rows else ("cddp",):
            sol = make_solver(ocp, name).solve(ref.x_ref, ref.u_ref, max_iter=200, tol=1e-10)
            assert sol.converged, (rows, name)
            solutions[rows, name] = sol
    assert solutions[False, "cddp"].us[1, cd.U["tau"]][0] < 0.45 * 0.4
    for name in ("cddp", "ipopt"):
        assert solutions[True, name].us[1, cd.U["tau"]][0] == pytest.approx(0.2, abs=1e-6)
        assert np.all(solutions[True, name].us[:, cd.U["tau"]] >= 0.2 - 1e-6)
    assert solutions[True, "cddp"].cost == pytest.approx(solutions[True, "ipopt"].cost, rel=1e-6)
