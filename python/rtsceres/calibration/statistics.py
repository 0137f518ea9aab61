"""Statistics of a refinement: is the noise model confirmed by the residuals?

With position covariances that describe the noise (generalised least squares), the weighted sum
of squared residuals at the solution, 2 * final_cost, follows a chi-square distribution with
r degrees of freedom (the redundancy), so the variance factor s0^2 = 2 * final_cost / r lies in
[chi2_{a/2}(r) / r, chi2_{1-a/2}(r) / r] with probability 1 - a.

`variance_factor_check(result)` takes r = num_residuals - num_parameters, the solver's count (and
its ``variance_factor``): right where every direction of the points has noise. Where some have
none (two EDM points on one ray without isotropic noise), SINGULARITY_FLOOR weighs them, they
carry no residual, and r overcounts: `refinement_statistics` computes the honest redundancy
r = sum_g tr(R Sigma_g) over the noise groups (the floor excluded; R the residual projector),
the factor 2 * final_cost / r with it, and Helmert's variance component of each noise group
(angle readings, EDM, camera, coordinates), which names the group whose residuals exceed its
sigma (docs/design.md, "Weighing readings as controls, and testing sensor terms").

Quantiles without scipy: the Wilson-Hilferty approximation chi2_p(r) = r (1 - 2/(9r) + z_p
sqrt(2/(9r)))^3, z_p the standard normal quantile (stdlib `statistics.NormalDist`). At the 2.5%,
50% and 97.5% quantiles its relative error is below 1e-2 for r >= 10, 1e-3 for r >= 30 and 1e-4
for r >= 100 (checked against scipy.stats.chi2 in tests/python/test_statistics.py); recordings
have r in the hundreds or more.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import Optional, Tuple

import numpy as np

__all__ = ["chi2_quantile", "variance_factor_interval", "VarianceFactorCheck", "variance_factor_check",
           "CONFIDENCE", "VarianceComponent", "RefinementStatistics", "refinement_statistics", "GROUP_LABELS"]

#: The default confidence of the variance factor's interval.
CONFIDENCE = 0.95


def chi2_quantile(p: float, dof: float) -> float:
    """The p-quantile of the chi-square distribution with `dof` degrees of freedom (Wilson-Hilferty)."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"a quantile's probability is in (0, 1), got {p!r}")
    if not (dof > 0 and math.isfinite(dof)):
        raise ValueError(f"degrees of freedom must be a positive number, got {dof!r}")
    z = NormalDist().inv_cdf(p)
    h = 2.0 / (9.0 * dof)
    return dof * max(1.0 - h + z * math.sqrt(h), 0.0) ** 3


def variance_factor_interval(dof: float, confidence: float = CONFIDENCE) -> Tuple[float, float]:
    """(lo, hi): where the variance factor of a refinement with `dof` degrees of freedom lies with
    probability `confidence` when its noise model is right."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence is in (0, 1), got {confidence!r}")
    a = 1.0 - confidence
    return chi2_quantile(a / 2.0, dof) / dof, chi2_quantile(1.0 - a / 2.0, dof) / dof


@dataclass(frozen=True)
class VarianceFactorCheck:
    """The variance factor of a refinement against its interval. `dof`: the redundancy the factor
    is divided by (an integer from `variance_factor_check`, the honest redundancy, a real number,
    from `refinement_statistics`)."""

    factor: float
    dof: float
    interval: Tuple[float, float]
    confidence: float

    @property
    def inside(self) -> bool:
        return self.interval[0] <= self.factor <= self.interval[1]

    def __str__(self) -> str:
        lo, hi = self.interval
        verdict = "inside" if self.inside else ("above: the residuals are larger than the noise model says"
                                                if self.factor > hi else
                                                "below: the residuals are smaller than the noise model says")
        dof = f"{self.dof:.0f}" if float(self.dof).is_integer() else f"{self.dof:.1f}"
        return (f"variance factor {self.factor:.3g} ({dof} degrees of freedom; {100 * self.confidence:.0f}% "
                f"interval {lo:.3g} .. {hi:.3g}: {verdict})")


def variance_factor_check(result, confidence: float = CONFIDENCE) -> VarianceFactorCheck:
    """The variance factor of an `OptimizeResult` with its chi-square interval."""
    dof = int(result.num_residuals - result.num_parameters)
    if dof <= 0:
        raise ValueError(f"the refinement has no redundancy ({result.num_residuals} residuals, "
                         f"{result.num_parameters} parameters): record more positions")
    return VarianceFactorCheck(float(result.variance_factor), dof, variance_factor_interval(dof, confidence), confidence)


# ---- the honest redundancy and the variance components of the noise groups ------------------

#: Display names of the noise groups (`measurement_covariance.NOISE_GROUPS`).
GROUP_LABELS = {"angle": "angle readings", "edm": "EDM", "pixel": "camera", "coordinate": "coordinates"}
#: A group whose redundancy share is below this has too few residuals of its own for an
#: estimate of its variance (its chi-square would have fewer than ~2 degrees of freedom); it is
#: kept at its stated variance.
MIN_GROUP_REDUNDANCY = 2.0


@dataclass(frozen=True)
class VarianceComponent:
    """The variance of one noise group estimated from the residuals, relative to the stated one.

    estimate: s_g = sigma_g^2 / sigma_g,stated^2 by Helmert's variance component estimation: the
        quadratic forms q_h = r^T W Sigma_h W r have E[q_h] = sum_j H_hj s_j with
        H_hj = tr(R Sigma_h R Sigma_j), R = W - W J (J^T W J)^-1 J^T W, so s = H^-1 q (the other
        groups' deviations do not leak into it); Cov(s) = 2 H^-1 for Gaussian noise;
    redundancy: r_g = tr(R Sigma_g), the group's share of the redundancy;
    dof: 1 / (H^-1)_gg, the effective degrees of freedom of the estimate (2 / Var(s_g));
    interval: 1 -+ z sqrt(2 (H^-1)_gg), where the estimate lies with probability `confidence`
        when the stated noise is right (normal approximation: the estimate is a difference of
        quadratic forms and may be negative for a group with few residuals of its own)."""

    group: str
    estimate: float
    redundancy: float
    dof: float
    interval: Tuple[float, float]
    confidence: float

    @property
    def ratio(self) -> float:
        """sigma_g / sigma_g,stated: how many times its stated sigma the group's noise is."""
        return math.sqrt(max(self.estimate, 0.0))

    @property
    def flagged(self) -> bool:
        """The group's residuals are larger than its stated sigma explains (above the interval)."""
        return self.estimate > self.interval[1]

    @property
    def below(self) -> bool:
        """Smaller than stated (below the interval): the stated sigma is pessimistic."""
        return self.estimate < self.interval[0]

    @property
    def label(self) -> str:
        return GROUP_LABELS.get(self.group, self.group)

    def verdict(self) -> str:
        lo, hi = self.interval
        size = f"{self.label} residuals {self.ratio:.2g}x their sigma"
        if self.estimate > hi:
            return size + " (larger than stated)"
        if self.estimate < lo:
            return size + " (smaller than stated)"
        return size

    def __str__(self) -> str:
        lo, hi = self.interval
        return (f"{self.label:15s} variance ratio {self.estimate:7.3g}, redundancy {self.redundancy:.1f}, "
                f"{100 * self.confidence:.1f}% interval {lo:.3g} .. {hi:.3g}"
                + ("  <-- " + self.verdict() if self.flagged or self.below else ""))


@dataclass(frozen=True)
class RefinementStatistics:
    """Is the stated noise confirmed by the residuals of a generalised least-squares fit?

    variance_factor: 2 final_cost / dof with the honest redundancy dof (the directions that only
        the SINGULARITY_FLOOR weighs do not count), against its chi-square interval;
    solver_dof: the solver's num_residuals - num_parameters; floor_redundancy: their difference;
    components: one `VarianceComponent` per noise group with noise (angles, EDM, camera,
        coordinates), each with its interval at the Bonferroni level that makes the chance of
        flagging any group of a right noise model 1 - confidence;
    flagged: the groups whose residuals are larger than their sigma (above their interval; a group
        below it is reported in the text, its sigma is pessimistic, not the cause of an excess)."""

    variance_factor: VarianceFactorCheck
    solver_dof: int
    floor_redundancy: float
    components: Tuple[VarianceComponent, ...]

    @property
    def flagged(self) -> Tuple[str, ...]:
        return tuple(c.group for c in self.components if c.flagged)

    def component(self, group: str) -> VarianceComponent:
        for c in self.components:
            if c.group == group:
                return c
        raise KeyError(f"no variance component {group!r}; there are {[c.group for c in self.components]}")

    @property
    def verdict(self) -> str:
        flagged = [c for c in self.components if c.flagged]
        if flagged:
            return "; ".join(c.verdict() for c in flagged)
        below = [c for c in self.components if c.below]
        if self.variance_factor.inside and not below:
            return "the residuals agree with the stated noise"
        if below:
            return "; ".join(c.verdict() for c in below)
        return "the variance factor is outside its interval, no single noise group is"

    def __str__(self) -> str:
        lines = [str(self.variance_factor),
                 f"  redundancy {self.variance_factor.dof:.1f} = {self.solver_dof} residuals - parameters, less "
                 f"{self.floor_redundancy:.1f} in directions without noise (SINGULARITY_FLOOR)"]
        lines += ["  " + str(c) for c in self.components]
        lines.append("  " + self.verdict)
        return "\n".join(lines)


def refinement_statistics(result, recording=None, noise=None, *, start=None, confidence: float = CONFIDENCE,
                          tools=None, method: str = "B", tool_weights=None, rotations: Optional[str] = None
                          ) -> RefinementStatistics:
    """The variance factor with its honest redundancy and the variance component of each noise
    group of a generalised least-squares refinement (docs/design.md, "Weighing readings as
    controls, and testing sensor terms").

    result: what `rtsceres.optimize(..., noise=...)` returned; it carries the recording's points,
        the start and the noise, so nothing else is needed. For a bare OptimizeResult pass the
        `recording`, the `noise` and the `start` model of the refinement (and tools, method,
        tool_weights, rotations as given to optimize).
    confidence: of the variance factor's interval, and the family-wise one of the groups' tests.

    The Jacobian is formed by central differences of the refined model's points
    (`rtsceres.calibration.point_jacobian`): the linearisation at the solution, as the solver's
    own standard deviations are.
    """
    from rtsceres.calibration.linearisation import linearise
    from rtsceres.calibration.measurement_covariance import position_covariance_components, position_covariances
    from rtsceres.calibration.optimization import TOOLS, observations_from_recording

    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence is in (0, 1), got {confidence!r}")
    obs = getattr(result, "observations", None) if recording is None else None
    noise = getattr(result, "noise", None) if noise is None else noise
    start = getattr(result, "start", None) if start is None else start
    options = getattr(result, "options", None)
    if rotations is None:
        rotations = options.rotations if options is not None else "manifold"
    if obs is None:
        if recording is None:
            raise ValueError("pass the recording the result was refined from (or the result of rtsceres.optimize)")
        obs = observations_from_recording(recording, tools=TOOLS if tools is None else tools, method=method,
                                          tool_weights=tool_weights)
    if noise is None:
        raise ValueError("the statistics need the noise model the refinement weighed the points with: refine with "
                         "optimize(..., noise=...) or pass noise=")
    if start is None:
        raise ValueError("pass start=, the model the refinement started from (its covariances are built from it)")
    if options is not None and options.gauge != "fixed":
        raise ValueError("the statistics need gauge='fixed' (in the free gauge the parameters are not determined)")
    components = position_covariance_components(start, obs, noise)
    covariances = (list(options.position_covariances) if options is not None and options.position_covariances
                   else position_covariances(start, obs, noise))
    lin = linearise(result, obs, covariances, rotations=rotations)
    return _statistics(result, lin, components, confidence)


#: Re-weighting iterations of the variance components (Foerstner's iteration: the weights by the
#: estimated variances, the residual re-projected), and their convergence (relative change).
COMPONENT_ITERATIONS = 10
COMPONENT_TOLERANCE = 1e-4
# An estimated variance ratio is floored at this in the re-weighting (a ratio <= 0 would make
# the covariance indefinite).
_SMALLEST_SCALE = 1e-2


def _pass(lin, components, groups, scales):
    """Traces and quadratic forms of the groups with the positions' points weighed by
    Sigma' = sum_g scales_g Sigma_g (scales 1: the fit's own weights): (t, q, H, redundancy), the
    residual re-projected onto the weights, r' = (I - J (J^T W' J)^-1 J^T W') r (the fit's
    solution with these weights, to first order)."""
    m = len(lin.names)
    G = len(groups)
    blocks = []
    N = np.zeros((m, m))
    b = np.zeros(m)
    for p, comp in enumerate(components):
        idx = lin.members[p]
        r = lin.residual[idx].reshape(-1)
        J = lin.jacobian[idx].reshape(-1, m)
        C = np.zeros((comp.size, comp.size))
        F_raw = []
        for g, c in zip(groups, scales):
            if g in comp.factors:
                F_raw.append(comp.factors[g])
                C += c * (comp.factors[g] @ comp.factors[g].T)
            else:
                v = comp.isotropic[g]  # (3k,) variance of each coordinate
                noisy = v > 0
                F_raw.append(np.diag(np.sqrt(v))[:, noisy])
                C += c * np.diag(v)
        L = np.linalg.cholesky(C)
        Jw = np.linalg.solve(L, J)
        ew = np.linalg.solve(L, r)
        N += Jw.T @ Jw
        b += Jw.T @ ew
        blocks.append((L, Jw, ew, F_raw))
    Q = np.linalg.inv(0.5 * (N + N.T))
    delta = Q @ b
    t = np.zeros(G)  # tr(W Sigma_g)
    q = np.zeros(G)  # r^T W Sigma_g W r
    P = np.zeros((G, m, m))  # sum_p X_g X_g^T, X_g = J~^T F~_g
    S = np.zeros((G, G))  # tr(W Sigma_h W Sigma_j)
    T = np.zeros((G, G, m, m))  # sum_p X_h (F~_h^T F~_j) X_j^T
    for L, Jw, ew, F_raw in blocks:
        e = ew - Jw @ delta
        F = [np.linalg.solve(L, f) if f.size else f for f in F_raw]
        X = [Jw.T @ f for f in F]
        for h in range(G):
            t[h] += np.sum(F[h] ** 2)
            q[h] += np.sum((F[h].T @ e) ** 2)
            P[h] += X[h] @ X[h].T
            for j in range(h, G):
                Y = F[h].T @ F[j]
                S[h, j] += np.sum(Y ** 2)
                T[h, j] += X[h] @ Y @ X[j].T
    H = np.zeros((G, G))
    for h in range(G):
        for j in range(h, G):
            H[h, j] = H[j, h] = S[h, j] - 2.0 * np.trace(Q @ T[h, j]) + np.trace(Q @ P[h] @ Q @ P[j])
    redundancy = t - np.array([np.trace(Q @ P[g]) for g in range(G)])
    return t, q, H, redundancy


def _statistics(result, lin, components, confidence: float) -> RefinementStatistics:
    from rtsceres.calibration.measurement_covariance import NOISE_GROUPS

    groups = list(NOISE_GROUPS)
    G = len(groups)
    t, q, H, redundancy = _pass(lin, components, groups, np.ones(G))
    floor = groups.index("floor")
    noisy = [g for g in range(G) if g != floor and t[g] > 0.0]
    dof = float(sum(redundancy[g] for g in noisy))
    if dof <= 0.0:
        raise ValueError("the refinement has no redundancy in the directions with noise: record more positions")
    var_s = 2.0 * sum(H[h, j] for h in noisy for j in noisy)
    effective = 2.0 * dof ** 2 / var_s
    lo, hi = variance_factor_interval(effective, confidence)
    check = VarianceFactorCheck(2.0 * float(result.final_cost) / dof, dof, (lo, hi), confidence)

    estimable = [g for g in noisy if redundancy[g] >= MIN_GROUP_REDUNDANCY]
    fixed = [g for g in noisy if g not in estimable]  # too few residuals of their own: as stated
    comps = []
    if estimable:
        # Helmert: E[q_h] = sum_j H_hj s_j (s_j the groups' variance ratios, the floor's 0), solved
        # jointly; then re-weighted by the estimates (Foerstner) until they settle, so that the
        # covariance 2 H^-1 of the estimates is that of the noise the data show: a group 3x its
        # sigma does not spread its excess, or its variance, over the others.
        scales = np.ones(G)
        for _ in range(COMPONENT_ITERATIONS):
            Hg = H[np.ix_(estimable, estimable)]
            rhs = q[estimable] - (H[np.ix_(estimable, fixed)] @ scales[fixed] if fixed else 0.0)
            estimate = np.linalg.solve(Hg, rhs)
            new = scales.copy()
            new[estimable] = np.maximum(estimate, _SMALLEST_SCALE)
            if np.max(np.abs(new - scales) / scales) < COMPONENT_TOLERANCE:
                break
            scales = new
            t, q, H, _ = _pass(lin, components, groups, scales)
        inverse = np.linalg.inv(H[np.ix_(estimable, estimable)])
        level = 1.0 - (1.0 - confidence) / len(estimable)
        z = NormalDist().inv_cdf(0.5 + level / 2.0)
        for k, g in enumerate(estimable):
            # Cov(s^) = 2 H^-1 for Gaussian noise; under "the stated sigma is right" for this
            # group its std is sd, at the others' estimated variances
            sd = math.sqrt(2.0 * inverse[k, k])
            comps.append(VarianceComponent(groups[g], float(estimate[k]), float(redundancy[g]), 2.0 / sd ** 2,
                                           (1.0 - z * sd, 1.0 + z * sd), level))
    solver_dof = int(result.num_residuals - result.num_parameters)
    return RefinementStatistics(check, solver_dof, float(redundancy[floor]), tuple(comps))
