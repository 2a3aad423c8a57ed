"""Gain design (Steps 1-3) and the checks of Assumption 1 and Theorem 1."""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_are

from protocol.errors import ScenarioError, TheoryError
from protocol.matrices import closed_loop_eigs, hops, nonzero_laplacian_eigs, pi_matrix, zoh
from protocol.scenario import RULES, Scenario
from protocol.threads import one_blas_thread

# Step 3 needs c > 1 / min Re lambda_k; this margin matches the 1.1 factor of the paper's example
DEFAULT_C_MARGIN = 1.1


def stabilizable(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> bool:
    """PBH test: ``rank [A - lambda I, B] = n`` for every ``Re lambda >= 0``."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if lam.real >= -tol:
            if np.linalg.matrix_rank(np.hstack([A - lam * np.eye(n), B]), tol=1e-8) < n:
                return False
    return True


def spanning_tree_roots(adj: np.ndarray) -> list[int]:
    """0-based roots r from which every agent is reached (j -> i when a_ij > 0)."""
    # r reaches i along j -> i: i is upstream of r in the transposed graph
    reach = np.isfinite(hops(adj.T))
    return [int(r) for r in np.flatnonzero(reach.all(axis=1))]


def design_gain(A: np.ndarray, B: np.ndarray, adj: np.ndarray, c: float | None = None
                ) -> tuple[np.ndarray, float]:
    """Steps 1-3: P from the CARE, ``K = -c B' P`` with ``c > 1 / min Re lambda_k``.

    Raises TheoryError when the graph has no directed spanning tree and ``c`` is left to the
    design (no ``lambda_k`` has a positive real part to divide by), ScenarioError when the
    CARE has no finite solution for these ``A``, ``B`` (entries too far apart in magnitude).
    """
    n = A.shape[0]
    min_re = float(np.min(nonzero_laplacian_eigs(adj).real))
    if c is None and (not spanning_tree_roots(adj) or min_re <= 0):
        raise TheoryError("graph.spanning_tree", "the graph has no directed spanning tree, so "
                          "the gain design has no c > 1 / min Re lambda_k: give [system] K, or "
                          "a graph in which one agent reaches every other")
    try:
        # scipy warns (a cast of nan) on its way to the error: the error says it all
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            P = solve_continuous_are(A, B, np.eye(n), np.eye(B.shape[1]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ScenarioError("system.A, system.B", "a pair whose Riccati equation (the gain "
                            "design's Step 1) has a finite solution, or [system] K given",
                            f"scipy: {str(exc).strip().splitlines()[0]}") from None
    if c is None:
        c = DEFAULT_C_MARGIN / min_re
    return -c * B.T @ P, c


def check_step(A: np.ndarray, B: np.ndarray, h: float) -> None:
    """Every rule's one-step map holds ``expm(A h)``: refuse a step over which it overflows
    (a growth ``exp(max Re lambda(A) h)`` beyond float64)."""
    with np.errstate(all="ignore"):
        Ad, Bd = zoh(A, B, h)
    if not (np.all(np.isfinite(Ad)) and np.all(np.isfinite(Bd))):
        growth = float(np.max(np.linalg.eigvals(A).real)) * h
        raise ScenarioError("run.h", "a step over which expm(A h) stays finite (max Re "
                            "lambda(A) h well below 709)", f"h = {h:g}: max Re lambda(A) h = {growth:.3g}")


@dataclass(frozen=True, eq=False)
class CheckReport:
    """Everything ``etcnet check`` prints; ``failures`` empty means runnable."""

    K: np.ndarray
    K_designed: bool
    c: float | None
    laplacian_eigs: np.ndarray
    closed_loop: list[np.ndarray]
    pi_max_re: float
    alpha_bound: float
    roots: list[int]
    is_stabilizable: bool
    failures: list[TheoryError]

    @property
    def ok(self) -> bool:
        return not self.failures


def resolve_gain(sc: Scenario) -> Scenario:
    """The scenario with ``K`` filled in by the gain design when it was omitted."""
    if sc.system.K is not None:
        return sc
    if not stabilizable(sc.system.A, sc.system.B):
        raise TheoryError("stabilizable", "(A, B) is not stabilizable, so no gain can be designed")
    K, c = design_gain(sc.system.A, sc.system.B, sc.graph.adjacency, sc.system.c)
    K.setflags(write=False)
    return dataclasses.replace(sc, system=dataclasses.replace(sc.system, K=K, c=c))


def check(sc: Scenario) -> CheckReport:
    """Assumption 1, Theorem 1 and the alpha bound; the gain designed if omitted."""
    with one_blas_thread():
        return _check(sc)


def _check(sc: Scenario) -> CheckReport:
    designed = sc.system.K is None
    check_step(sc.system.A, sc.system.B, sc.run.h)
    sc = resolve_gain(sc)
    A, B, K, adj = sc.system.A, sc.system.B, sc.system.K, sc.graph.adjacency
    BK = B @ K
    lams = nonzero_laplacian_eigs(adj)
    cl = closed_loop_eigs(A, BK, lams)
    pi_max = float(np.max(np.linalg.eigvals(pi_matrix(A, BK, adj)).real))
    roots = spanning_tree_roots(adj)
    stab = stabilizable(A, B)
    failures: list[TheoryError] = []
    if not stab:
        failures.append(TheoryError("stabilizable", "(A, B) is not stabilizable"))
    if not roots:
        failures.append(TheoryError("graph.spanning_tree", "the graph has no directed spanning tree"))
    bad = [k for k, ev in enumerate(cl) if np.max(ev.real) >= 0]
    if bad:
        k = bad[0]
        failures.append(TheoryError(
            "theorem1", f"A + lambda BK is not Hurwitz for lambda = {_c(lams[k])}: "
            f"eigenvalues {', '.join(_c(e) for e in cl[k])}"))
    alpha = sc.trigger.alpha
    if pi_max < 0 and alpha >= -pi_max:
        failures.append(TheoryError(
            "trigger.alpha", f"expected 0 < alpha < -max Re lambda(Pi) = {-pi_max:.6g}, found {alpha:g}"))
    return CheckReport(K=K, K_designed=designed, c=sc.system.c, laplacian_eigs=lams, closed_loop=cl,
                       pi_max_re=pi_max, alpha_bound=-pi_max, roots=roots, is_stabilizable=stab,
                       failures=failures)


def _c(z: complex) -> str:
    z = complex(z)
    return f"{z.real:.6g}" if abs(z.imag) < 1e-12 else f"{z.real:.6g}{z.imag:+.6g}j"


def format_report(sc: Scenario, rep: CheckReport) -> str:
    """Human-readable lines of a :class:`CheckReport`."""
    lines = [f"scenario {sc.name}: N = {sc.N} agents, n = {sc.n}, m = {sc.system.m}"]
    lines.append(f"K = {np.array2string(rep.K, precision=6)}" +
                 (f"  (designed, c = {rep.c:.6g})" if rep.K_designed else ""))
    lines.append(f"(A, B) stabilizable: {'yes' if rep.is_stabilizable else 'NO'}")
    lines.append("directed spanning tree: " +
                 (f"yes, roots {[r + 1 for r in rep.roots]}" if rep.roots else "NO"))
    lines.append("Theorem 1, eigenvalues of A + lambda_k BK:")
    for lam, ev in zip(rep.laplacian_eigs, rep.closed_loop):
        flag = "ok" if np.max(ev.real) < 0 else "NOT Hurwitz"
        lines.append(f"  lambda = {_c(lam):>18}: {', '.join(_c(e) for e in ev)}  [{flag}]")
    lines.append(f"max Re lambda(Pi) = {rep.pi_max_re:.6g}; alpha = {sc.trigger.alpha:g} "
                 f"(bound {rep.alpha_bound:.6g})")
    if sc.trigger.rule == "predictor-rebase":
        lines.append("note: predictor-rebase (input-error trigger, re-based records) is outside "
                     "Theorem 1: these checks hold for its closed loop, its savings are measured, not proved")
    elif sc.trigger.rule not in RULES:
        lines.append(f"note: rule {sc.trigger.spec} is outside Theorem 1 (the paper's trigger "
                     "only): these checks hold for the closed loop, its trigger is measured")
    lines.extend(f"FAIL {f}" for f in rep.failures)
    lines.append("result: " + ("ok" if rep.ok else "refused"))
    return "\n".join(lines)
