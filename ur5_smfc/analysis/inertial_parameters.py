"""Inertial parameters of a serial arm: base parameters and physically consistent identification.

The rigid-body torque of the arm is linear in its standard parameters (Atkeson, An and
Hollerbach 1986): per link i, in the frame of joint i,

    pi_i = (m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz)

(mass [kg], first moment [kg m], inertia about the joint frame's origin [kg m^2]: Pinocchio's
``Inertia.toDynamicParameters`` order), followed by one rotor inertia I_a,j [kg m^2] a joint:

    tau = Y(q, qd, qdd) pi,        Y = [Pinocchio's joint-torque regressor | diag(qdd)].

Base parameters (Gautier 1991; Khalil and Dombre, "Modeling, Identification and Control of
Robots", ch. 12): a QR decomposition with column pivoting of Y stacked over random states,
Y P = Q R, has rank r; the first r pivoted columns are independent and every other column is
a combination of them, so ``Y pi = Y_b beta`` with ``beta = K pi``, K = [I | R11^-1 R12] in
the pivoted order (:class:`BaseParameters`).

Physical consistency (Wensing, Kim and Slotine, "Linear matrix inequalities for physically
consistent inertial parameter identification: a statistical perspective on the mass
distribution", IEEE RA-L 3(1), 2017): a link's parameters come from a real mass
distribution rho if and only if its 4x4 pseudo-inertia

    J = [[Sigma, h], [h^T, m]],   Sigma = tr(I)/2 1_3 - I,   h = m c

(the second moment int rho [x; 1][x; 1]^T dV about the frame's origin) is positive
semidefinite; J positive definite means m > 0 and the inertia about the centre of mass
positive definite with strict triangle inequalities (:func:`pseudo_inertia`,
:func:`link_consistency`). :func:`fit_consistent_parameters` solves the least squares of
``Y pi = tau`` under J_i >= margin (a semidefinite program, cvxpy with Clarabel) in two
stages: the best fit, then, among the sets that fit within a relative tolerance of it,
the one closest to a prior (Kufieta's Model C) in the distance of their pseudo-inertias,
which fixes the directions the data cannot see.

Plain numerics: arrays in, arrays out (no file I/O).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ur5_smfc.core.errors import ConfigurationError, Ur5SmfcError

__all__ = [
    "LINK_PARAMETER_NAMES",
    "N_LINK_PARAMETERS",
    "InertialParameterError",
    "parameter_names",
    "inertia_from_vector",
    "link_parameters",
    "link_from_parameters",
    "pseudo_inertia",
    "parameters_from_pseudo_inertia",
    "LinkConsistency",
    "link_consistency",
    "BaseParameters",
    "base_parameters",
    "ConsistentFitSettings",
    "ConsistentFit",
    "fit_consistent_parameters",
]

#: Per-link parameter names, Pinocchio's ``toDynamicParameters`` order (joint frame).
LINK_PARAMETER_NAMES: tuple[str, ...] = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
N_LINK_PARAMETERS = 10


class InertialParameterError(Ur5SmfcError):
    """The data or the convex program cannot give the parameters (infeasible, not excited, solver failure)."""


def parameter_names(n_links: int, armature: bool = True) -> tuple[str, ...]:
    """``m_1, mx_1, .. Izz_n`` then ``Ia_1 .. Ia_n`` (the rotor inertias) when ``armature``."""
    if isinstance(n_links, bool) or not isinstance(n_links, int) or n_links < 1:
        raise ConfigurationError("n_links", n_links, "an integer >= 1")
    names = [f"{p}_{i + 1}" for i in range(n_links) for p in LINK_PARAMETER_NAMES]
    if armature:
        names += [f"Ia_{i + 1}" for i in range(n_links)]
    return tuple(names)


def _vector10(pi: np.ndarray, key: str = "pi") -> np.ndarray:
    p = np.asarray(pi, dtype=float)
    if p.shape != (N_LINK_PARAMETERS,) or not np.all(np.isfinite(p)):
        raise ConfigurationError(key, pi, f"{N_LINK_PARAMETERS} finite numbers {LINK_PARAMETER_NAMES}")
    return p


def inertia_from_vector(ixx: float, ixy: float, iyy: float, ixz: float, iyz: float, izz: float) -> np.ndarray:
    """The symmetric 3x3 tensor of six components (Pinocchio's order) [kg m^2]."""
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)


def link_parameters(mass_kg: float, com_m: np.ndarray, inertia_com_kgm2: np.ndarray) -> np.ndarray:
    """The 10 standard parameters of a body in the frame its ``com_m`` and tensor are given in.

    ``I_origin = I_com + m (|c|^2 1 - c c^T)`` (parallel-axis theorem), first moment m c.
    """
    c = np.asarray(com_m, dtype=float)
    ic = np.asarray(inertia_com_kgm2, dtype=float)
    if c.shape != (3,) or ic.shape != (3, 3) or not (np.all(np.isfinite(c)) and np.all(np.isfinite(ic))):
        raise ConfigurationError("link", (com_m, inertia_com_kgm2), "a centre of mass (3,) and a tensor (3, 3), finite")
    if not np.isfinite(mass_kg):
        raise ConfigurationError("link.mass_kg", mass_kg, "a finite mass [kg]")
    io = ic + mass_kg * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([mass_kg, *(mass_kg * c), io[0, 0], io[0, 1], io[1, 1], io[0, 2], io[1, 2], io[2, 2]])


def link_from_parameters(pi: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass [kg], centre of mass [m], inertia about it [kg m^2]) of 10 standard parameters.

    The inverse of :func:`link_parameters`.

    Raises:
        InertialParameterError: a mass that is not positive (no centre of mass).
    """
    p = _vector10(pi)
    m = float(p[0])
    if not m > 0.0:
        raise InertialParameterError(f"a link with mass {m:.6g} kg has no centre of mass")
    c = p[1:4] / m
    io = inertia_from_vector(*p[4:])
    ic = io - m * (c @ c * np.eye(3) - np.outer(c, c))
    return m, c, 0.5 * (ic + ic.T)


def pseudo_inertia(pi: np.ndarray) -> np.ndarray:
    """The 4x4 pseudo-inertia J = [[tr(I)/2 1 - I, h], [h^T, m]] of 10 parameters (Wensing et al. 2017, eq. 7).

    J = int rho(x) [x; 1][x; 1]^T dV over the body: [kg m^2] above the diagonal's last
    element, [kg m] in the last column, [kg] in the corner.
    """
    p = _vector10(pi)
    inertia = inertia_from_vector(*p[4:])
    sigma = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    j = np.empty((4, 4))
    j[:3, :3] = sigma
    j[:3, 3] = j[3, :3] = p[1:4]
    j[3, 3] = p[0]
    return j


def parameters_from_pseudo_inertia(j: np.ndarray) -> np.ndarray:
    """The inverse of :func:`pseudo_inertia`: I = tr(Sigma) 1 - Sigma, h, m."""
    j = np.asarray(j, dtype=float)
    if j.shape != (4, 4) or not np.all(np.isfinite(j)) or not np.allclose(j, j.T, rtol=0.0, atol=1e-12):
        raise ConfigurationError("pseudo_inertia", j, "a finite symmetric 4x4 matrix")
    sigma = j[:3, :3]
    inertia = np.trace(sigma) * np.eye(3) - sigma
    return np.array([j[3, 3], *j[:3, 3], inertia[0, 0], inertia[0, 1], inertia[1, 1], inertia[0, 2], inertia[1, 2],
                     inertia[2, 2]])


@dataclass(frozen=True)
class LinkConsistency:
    """The physical-consistency figures of one link's parameters.

    Attributes:
        mass_kg: m.
        principal_moments_kgm2: eigenvalues of the inertia about the centre of mass, ascending.
        triangle_margin_kgm2: min over the principal moments of (I_a + I_b - I_c) (> 0: strict
            triangle inequalities).
        pseudo_inertia_min_eigenvalue: smallest eigenvalue of the pseudo-inertia with lengths in
            ``length_scale_m`` units [kg] (> 0: consistent, strictly).
        consistent: all three positive.
    """

    mass_kg: float
    principal_moments_kgm2: tuple[float, float, float]
    triangle_margin_kgm2: float
    pseudo_inertia_min_eigenvalue: float
    consistent: bool


def _length_scaling(length_scale_m: float) -> np.ndarray:
    if not (isinstance(length_scale_m, (int, float)) and np.isfinite(length_scale_m) and length_scale_m > 0):
        raise ConfigurationError("length_scale_m", length_scale_m, "a positive length [m]")
    return np.array([1.0 / length_scale_m] * 3 + [1.0])


def link_consistency(pi: np.ndarray, length_scale_m: float = 0.1) -> LinkConsistency:
    """Mass, principal moments about the centre of mass, triangle margin and the pseudo-inertia's
    smallest eigenvalue (lengths in ``length_scale_m``) of 10 parameters."""
    p = _vector10(pi)
    d = _length_scaling(length_scale_m)
    j_min = float(np.linalg.eigvalsh(d[:, None] * pseudo_inertia(p) * d[None, :])[0])
    if p[0] > 0:
        _, _, ic = link_from_parameters(p)
        eig = np.linalg.eigvalsh(ic)
        triangle = float(min(eig[0] + eig[1] - eig[2], eig[0] + eig[2] - eig[1], eig[1] + eig[2] - eig[0]))
    else:
        eig, triangle = np.full(3, np.nan), float("nan")
    ok = bool(p[0] > 0 and eig[0] > 0 and triangle > 0 and j_min > 0)
    return LinkConsistency(float(p[0]), (float(eig[0]), float(eig[1]), float(eig[2])), triangle, j_min, ok)


# ---------------------------------------------------------------------------------- base parameters


@dataclass(frozen=True, eq=False)
class BaseParameters:
    """The identifiable combinations of the standard parameters: ``Y pi = Y[:, columns] (K pi)``.

    Attributes:
        columns: the independent columns of the full regressor, ascending (r,).
        combination: K (r, p): beta = K pi; K[:, columns] is the identity.
        names: the full regressor's p column names.
    """

    columns: np.ndarray
    combination: np.ndarray
    names: tuple[str, ...]

    @property
    def rank(self) -> int:
        """r, the number of base parameters."""
        return int(len(self.columns))

    def base(self, pi: np.ndarray) -> np.ndarray:
        """beta = K pi (r,) of a full parameter vector (p,)."""
        return self.combination @ np.asarray(pi, dtype=float)

    def base_names(self) -> tuple[str, ...]:
        """The names of the independent columns (each base parameter's leading term)."""
        return tuple(self.names[c] for c in self.columns)

    def expressions(self, tol: float = 1e-9, digits: int = 4) -> tuple[str, ...]:
        """Each base parameter in words: ``Izz_2 + 0.425 mx_3 + ...`` (terms below ``tol`` left out)."""
        out = []
        for k, c in enumerate(self.columns):
            terms = [self.names[c]]
            for j in np.flatnonzero(np.abs(self.combination[k]) > tol):
                if j == c:
                    continue
                a = float(self.combination[k, j])
                size = "" if abs(abs(a) - 1.0) < tol else f"{abs(a):.{digits}g} "
                terms.append(f"{'-' if a < 0 else '+'} {size}{self.names[j]}")
            out.append(" ".join(terms))
        return tuple(out)


def base_parameters(regressor_rows: np.ndarray, names: Sequence[str], tol: float = 1e-9) -> BaseParameters:
    """Base parameters of a regressor stacked over generic states, by QR with column pivoting.

    Y P = Q R with |R_11| >= |R_22| >= ...; the rank r counts |R_kk| > ``tol`` |R_11|; the
    first r pivoted columns are kept and beta = pi_1 + R11^-1 R12 pi_2 (Gautier 1991).

    Args:
        regressor_rows: (n, p) rows of the full regressor over states that excite every
            identifiable combination (random states).
        names: p column names.
        tol: relative rank threshold.

    Raises:
        ConfigurationError: a malformed regressor, names of another length, tol outside (0, 1).
        InertialParameterError: a regressor of rank 0.
    """
    y = np.asarray(regressor_rows, dtype=float)
    names = tuple(names)
    if y.ndim != 2 or y.shape[1] != len(names) or y.shape[0] < y.shape[1] or not np.all(np.isfinite(y)):
        raise ConfigurationError("regressor_rows", y.shape, f"a finite (n >= {len(names)}, {len(names)}) array")
    if not (isinstance(tol, float) and 0.0 < tol < 1.0):
        raise ConfigurationError("tol", tol, "a relative threshold in (0, 1)")
    _, r_mat, perm = scipy.linalg.qr(y, mode="economic", pivoting=True)
    d = np.abs(np.diag(r_mat))
    if not d[0] > 0:
        raise InertialParameterError("the regressor is zero: no parameter is identifiable")
    rank = int(np.sum(d > tol * d[0]))
    p = y.shape[1]
    kept, rest = perm[:rank], perm[rank:]
    k = np.zeros((rank, p))
    k[:, kept] = np.eye(rank)
    if len(rest):
        k[:, rest] = scipy.linalg.solve_triangular(r_mat[:rank, :rank], r_mat[:rank, rank:])
    order = np.argsort(kept)
    k = k[order]
    k[np.abs(k) < 1e-12] = 0.0
    return BaseParameters(columns=kept[order], combination=k, names=names)


# ---------------------------------------------------------------------------------- consistent fit


@dataclass(frozen=True)
class ConsistentFitSettings:
    """Settings of :func:`fit_consistent_parameters`.

    Attributes:
        length_scale_m: L, the length unit of the pseudo-inertias in the constraints and the
            prior's distance (a link's size) [m].
        margin_kg: every pseudo-inertia with lengths in units of L is at least this times the
            identity: J_i >= margin diag(L^2, L^2, L^2, 1) [kg] (strict consistency: masses of at
            least 1 g, second moments of at least margin L^2 [kg m^2]).
        fit_tolerance: the second stage keeps the mean squared torque error within
            (1 + fit_tolerance) of the best consistent fit's ...
        fit_floor_nm: ... plus this RMS squared [N m] (for data that a consistent set fits
            exactly, where the relative tolerance would leave the solver no room).
        solver: the cvxpy solver (an SDP solver: ``CLARABEL`` or ``SCS``).
    """

    length_scale_m: float = 0.1
    margin_kg: float = 1e-3
    fit_tolerance: float = 0.01
    fit_floor_nm: float = 1e-6
    solver: str = "CLARABEL"

    def __post_init__(self) -> None:
        """Validate every field."""
        _length_scaling(self.length_scale_m)
        for key in ("margin_kg", "fit_tolerance", "fit_floor_nm"):
            v = getattr(self, key)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ConfigurationError(key, v, "a positive number")
        if self.solver not in ("CLARABEL", "SCS"):
            raise ConfigurationError("solver", self.solver, "'CLARABEL' or 'SCS'")


@dataclass(frozen=True, eq=False)
class ConsistentFit:
    """A physically consistent full parameter set fitted to torques.

    Attributes:
        parameters: pi (10 n + n,): the links' standard parameters then the rotor inertias.
        rms_best_nm: RMS torque error of the best consistent fit (stage 1) over the rows [N m].
        rms_nm: RMS torque error of ``parameters`` (stage 2) [N m].
        prior_distance: the stage-2 objective: sum over links of ||D (J_i - J0_i) D||_F^2 / m0_i^2
            (D = diag(1/L, 1/L, 1/L, 1)), dimensionless.
        status: the solver's status of each stage.
        n_rows: torque rows fitted.
        settings: the settings used.
    """

    parameters: np.ndarray
    rms_best_nm: float
    rms_nm: float
    prior_distance: float
    status: tuple[str, str]
    n_rows: int
    settings: ConsistentFitSettings

    def link(self, i: int) -> np.ndarray:
        """The 10 parameters of link ``i`` (0-based)."""
        return self.parameters[N_LINK_PARAMETERS * i : N_LINK_PARAMETERS * (i + 1)]


def _check_blocks(blocks: Sequence[tuple[np.ndarray, np.ndarray]], p: int) -> tuple[np.ndarray, np.ndarray]:
    if not blocks:
        raise InertialParameterError("the fit needs at least one block of rows")
    ys, taus = [], []
    for y, tau in blocks:
        y, tau = np.asarray(y, dtype=float), np.asarray(tau, dtype=float)
        if y.ndim != 2 or y.shape[1] != p or tau.shape != (y.shape[0],):
            raise ConfigurationError("blocks", (y.shape, tau.shape), f"regressor (n, {p}) and torques (n,)")
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(tau))):
            raise ConfigurationError("blocks", "non-finite values", "finite regressor and torques")
        ys.append(y)
        taus.append(tau)
    return np.vstack(ys), np.concatenate(taus)


_ACCEPTED = ("optimal", "optimal_inaccurate")


def fit_consistent_parameters(
    blocks: Sequence[tuple[np.ndarray, np.ndarray]], prior: np.ndarray, n_links: int,
    settings: ConsistentFitSettings | None = None,
) -> ConsistentFit:
    """LMI-constrained least squares of ``Y pi = tau`` with a prior in the unseen directions.

    Stage 1: e* = min ||Y pi - tau||^2 subject to J_i(pi) >= margin D^-2 (every link) and
    I_a >= 0. Stage 2: min sum_i ||D (J_i - J_i(prior)) D||_F^2 / m_i(prior)^2 subject to the same
    and ||Y pi - tau||^2 <= (1 + fit_tolerance) e* + n fit_floor^2. The rotor inertias carry no prior: a
    direction that mixes one with a link's inertia takes the link's prior. The squares are
    taken on the QR factor of the scaled regressor (exact: ||Y pi - tau||^2 = ||R x - Q^T tau||^2
    + ||tau||^2 - ||Q^T tau||^2). The result is checked (consistency, fit) after the solver.

    Args:
        blocks: (Y (n_b, 11 n), tau (n_b,)) per block of rows (a movement) [N m].
        prior: the prior's full parameters (11 n,), every link mass positive.
        n_links: n.
        settings: :class:`ConsistentFitSettings`.

    Raises:
        ConfigurationError: malformed blocks or prior.
        InertialParameterError: a solver failure, or a result that is not consistent.
    """
    import cvxpy as cp  # a heavy import, for this function only

    st = settings or ConsistentFitSettings()
    n_par = (N_LINK_PARAMETERS + 1) * n_links
    y, tau = _check_blocks(blocks, n_par)
    prior = np.asarray(prior, dtype=float)
    if prior.shape != (n_par,) or not np.all(np.isfinite(prior)):
        raise ConfigurationError("prior", prior.shape, f"{n_par} finite parameters")
    prior_mass = prior[: N_LINK_PARAMETERS * n_links : N_LINK_PARAMETERS]
    if np.any(prior_mass <= 0):
        raise ConfigurationError("prior", prior_mass.tolist(), "link masses > 0")
    length = st.length_scale_m
    # variables in the prior's units: mass m0, first moment m0 L, second moment m0 L^2; armature 1
    scale = np.concatenate([np.repeat(m0 * np.array([1.0, length, length**2]), (1, 3, 6)) for m0 in prior_mass]
                           + [np.ones(n_links)])
    q_mat, r_mat = np.linalg.qr(y * scale)
    b = q_mat.T @ tau
    rest = max(float(tau @ tau - b @ b), 0.0)
    x = cp.Variable(n_par)
    d = _length_scaling(length)
    d_mat = np.outer(d, d)

    def scaled_j(k: int, m0: float) -> cp.Expression:
        # D J D / m0 of link k, linear in x (units of the link's prior mass)
        i = N_LINK_PARAMETERS * k
        xs = [x[i + j] * scale[i + j] / m0 for j in range(N_LINK_PARAMETERS)]
        m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = xs
        half = 0.5 * (ixx + iyy + izz)
        rows = [[half - ixx, -ixy, -ixz, hx], [-ixy, half - iyy, -iyz, hy], [-ixz, -iyz, half - izz, hz],
                [hx, hy, hz, m]]
        return cp.multiply(d_mat, cp.bmat(rows))

    js = [scaled_j(k, float(m0)) for k, m0 in enumerate(prior_mass)]
    cons = [js[k] >> (st.margin_kg / float(prior_mass[k])) * np.eye(4) for k in range(n_links)]
    cons.append(x[N_LINK_PARAMETERS * n_links :] >= 0)
    sse = cp.sum_squares(r_mat @ x - b)
    stage1 = cp.Problem(cp.Minimize(sse), cons)
    try:
        stage1.solve(solver=st.solver)
    except cp.error.SolverError as err:
        raise InertialParameterError(f"stage 1 (best consistent fit): {st.solver} failed ({err})") from err
    if stage1.status not in _ACCEPTED:
        raise InertialParameterError(f"stage 1 (best consistent fit): {st.solver} returned {stage1.status}")
    best = max(float(stage1.value), 0.0)
    prior_j = [d_mat * pseudo_inertia(prior[N_LINK_PARAMETERS * k : N_LINK_PARAMETERS * (k + 1)]) / float(m0)
               for k, m0 in enumerate(prior_mass)]
    distance = sum(cp.sum_squares(js[k] - prior_j[k]) for k in range(n_links))
    budget = best + st.fit_tolerance * (best + rest) + len(tau) * st.fit_floor_nm**2
    # the budget as a second-order cone, ||R x - b|| <= sqrt(budget) (better conditioned than its square)
    stage2 = cp.Problem(cp.Minimize(distance), [*cons, cp.norm(r_mat @ x - b) <= float(np.sqrt(budget))])
    try:
        stage2.solve(solver=st.solver)
    except cp.error.SolverError as err:
        raise InertialParameterError(f"stage 2 (prior): {st.solver} failed ({err})") from err
    if stage2.status not in _ACCEPTED:
        raise InertialParameterError(f"stage 2 (prior): {st.solver} returned {stage2.status}")
    pi = np.asarray(x.value, dtype=float) * scale
    pi[N_LINK_PARAMETERS * n_links :] = np.maximum(pi[N_LINK_PARAMETERS * n_links :], 0.0)
    for k in range(n_links):
        c = link_consistency(pi[N_LINK_PARAMETERS * k : N_LINK_PARAMETERS * (k + 1)], length)
        if not c.consistent:
            raise InertialParameterError(f"link {k + 1}: the solver's result is not physically consistent ({c})")
    n = len(tau)
    err = y @ pi - tau
    rms_fit = float(np.sqrt(np.mean(err**2)))
    rms_best = float(np.sqrt((best + rest) / n))
    allowed = float(np.sqrt((budget + rest) / n))
    if not rms_fit <= allowed * 1.01:
        raise InertialParameterError(f"stage 2 left the fit: RMS {rms_fit:.3g} N m against {allowed:.3g} N m allowed")
    return ConsistentFit(
        parameters=pi,
        rms_best_nm=rms_best,
        rms_nm=rms_fit,
        prior_distance=float(stage2.value),
        status=(str(stage1.status), str(stage2.status)),
        n_rows=int(n),
        settings=st,
    )
