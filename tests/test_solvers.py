"""trackjax.solvers: Newton without gradient + one live step carries the implicit derivative.

Residuals with hand-checkable roots (scalar and vector), the implicit gradient against
central finite differences and against jax.grad through an unrolled, fully differentiated
Newton iteration with the exact Jacobian, forward and reverse mode, jit and vmap.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trackjax.solvers import newton_implicit, newton_implicit_elementwise


def circle_line(p, x):
    """x on the circle of radius p[0] and the line x1 = p[1] x0 (x0 > 0): the root is
    x0 = p0 / sqrt(1 + p1^2), x1 = p1 x0."""
    return jnp.stack([x[0] ** 2 + x[1] ** 2 - p[0] ** 2, x[1] - p[1] * x[0]])


def circle_line_root(p):
    x0 = p[0] / jnp.sqrt(1.0 + p[1] ** 2)
    return jnp.stack([x0, p[1] * x0])


def sqrt_residual(a, x):
    """x^2 - a = 0, elementwise: x* = sqrt(a), dx*/da = 1 / (2 sqrt(a))."""
    return x * x - a


P = jnp.asarray([2.0, 0.75])
X0 = jnp.asarray([1.0, 1.0])


def test_vector_root_and_implicit_gradient_by_hand():
    x = newton_implicit(circle_line, P, X0, 12)
    np.testing.assert_allclose(x, circle_line_root(P), rtol=1e-14)
    np.testing.assert_allclose(circle_line(P, x), 0.0, atol=1e-13)
    # dx*/dp in closed form: x0 = p0 (1 + p1^2)^-1/2, x1 = p1 x0
    c = 1.0 / np.sqrt(1.0 + 0.75**2)
    hand = np.array([[c, -2.0 * 0.75 * c**3],
                     [0.75 * c, 2.0 * (c - 0.75**2 * c**3)]])
    jac = jax.jacrev(lambda p: newton_implicit(circle_line, p, X0, 12))(P)
    np.testing.assert_allclose(jac, hand, rtol=1e-8)  # J is a central difference: ~1e-10
    np.testing.assert_allclose(jax.jacfwd(lambda p: newton_implicit(circle_line, p, X0, 12))(P),
                               jac, rtol=1e-12)


def test_linear_system_is_solved_in_one_step():
    """r = A x - b(p): central differences are exact for a linear r (up to rounding), so one
    Newton step lands on A^-1 b and the live step leaves it there."""
    a = jnp.asarray([[3.0, 1.0, 0.0], [1.0, 4.0, 1.0], [0.0, 1.0, 5.0]])
    res = lambda p, x: a @ x - p * jnp.asarray([1.0, 2.0, 3.0])
    x = newton_implicit(res, 2.0, jnp.zeros(3), 1)
    ref = np.linalg.solve(np.asarray(a), 2.0 * np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(x, ref, rtol=1e-9)
    g = jax.grad(lambda p: jnp.sum(newton_implicit(res, p, jnp.zeros(3), 1)))(2.0)
    assert float(g) == pytest.approx(np.sum(ref) / 2.0, rel=1e-9)  # x* is linear in p


def test_scalar_elementwise_root_and_gradient_by_hand():
    a = jnp.asarray([0.5, 2.0, 9.0])
    x = newton_implicit_elementwise(sqrt_residual, a, jnp.ones(3), 8)
    np.testing.assert_allclose(x, np.sqrt(np.asarray(a)), rtol=1e-15)
    g = jax.grad(lambda aa: jnp.sum(newton_implicit_elementwise(sqrt_residual, aa,
                                                                jnp.ones(3), 8)))(a)
    np.testing.assert_allclose(g, 0.5 / np.sqrt(np.asarray(a)), rtol=1e-14)  # exact slope


def _unrolled_newton(res, p, x0, n):
    """Plain Newton with the exact Jacobian, every step differentiated."""
    x = x0
    for _ in range(n):
        x = x - jnp.linalg.solve(jax.jacfwd(lambda xx: res(p, xx))(x), res(p, x))
    return x


def test_implicit_gradient_equals_grad_through_unrolled_newton_and_finite_differences():
    def objective(p, solve):
        x = solve(p)
        return x[0] ** 3 + jnp.sin(x[1]) * p[0]  # depends on p directly too

    implicit = lambda p: newton_implicit(circle_line, p, X0, 12)
    unrolled = lambda p: _unrolled_newton(circle_line, p, X0, 12)
    g_imp = np.asarray(jax.grad(objective)(P, implicit))
    g_unr = np.asarray(jax.grad(objective)(P, unrolled))
    np.testing.assert_allclose(g_imp, g_unr, rtol=1e-8)
    fd = np.zeros(2)
    for k in range(2):
        h = 1e-6 * np.eye(2)[k]
        fd[k] = (float(objective(P + h, implicit)) - float(objective(P - h, implicit))) / 2e-6
    np.testing.assert_allclose(g_imp, fd, rtol=1e-6)


def test_derivative_flows_through_closed_over_arrays():
    """A residual that closes over a traced value (as the vehicles' road heights)."""
    def root_of(c):
        return newton_implicit(lambda p, x: circle_line(p, x) - jnp.stack([0.0, c]), P, X0, 12)

    # x1 = p1 x0 + c on the circle: d(x0)/dc by central differences of the solution
    g = float(jax.grad(lambda c: root_of(c)[0])(0.1))
    fd = (float(root_of(0.1 + 1e-6)[0]) - float(root_of(0.1 - 1e-6)[0])) / 2e-6
    assert g == pytest.approx(fd, rel=1e-6)


def test_jit_and_vmap():
    ps = jnp.asarray([[1.0, 0.2], [2.0, 0.75], [3.0, 1.5]])
    solve = lambda p: newton_implicit(circle_line, p, X0, 12)
    batched = np.asarray(jax.jit(jax.vmap(solve))(ps))
    looped = np.stack([np.asarray(solve(p)) for p in ps])
    np.testing.assert_allclose(batched, looped, rtol=1e-14)
    np.testing.assert_allclose(batched, np.asarray(jax.vmap(circle_line_root)(ps)), rtol=1e-13)
    g_b = jax.jit(jax.vmap(jax.grad(lambda p: solve(p)[0])))(ps)
    g_l = np.stack([np.asarray(jax.grad(lambda p: solve(p)[0])(p)) for p in ps])
    np.testing.assert_allclose(g_b, g_l, rtol=1e-12)
    el = lambda a: newton_implicit_elementwise(sqrt_residual, a, jnp.ones_like(a), 8)
    np.testing.assert_allclose(jax.jit(el)(jnp.asarray([4.0, 16.0])), [2.0, 4.0], rtol=1e-15)


@pytest.mark.parametrize("n_steps", [0, -1, 2.5])
def test_bad_step_count_is_rejected(n_steps):
    with pytest.raises(ValueError, match="n_steps.*allowed: an integer >= 1"):
        newton_implicit(circle_line, P, X0, n_steps)
    with pytest.raises(ValueError, match="n_steps"):
        newton_implicit_elementwise(sqrt_residual, 2.0, jnp.ones(()), n_steps)
