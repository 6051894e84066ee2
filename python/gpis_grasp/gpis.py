"""The GPIS as users hold it: argument broadcasting, warnings, fitting, prior samples."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gpis_grasp import _core
from gpis_grasp._arrays import real_array, real_scalar

__all__ = ["GPIS", "GPISWarning", "sample_prior_shape"]

#: The order of log_marginal_likelihood_gradient()'s entries (derivatives in the logs of these).
ALL_HYPERPARAMETERS = (
    "length_scale",
    "variance",
    "value_noise_scale",
    "gradient_noise_scale",
    "normal_scale",
)


#: With a constant prior mean, fit_hyperparameters() keeps the length scale at least this many
#: extents of the observed points by default. The likelihood of surface data always prefers
#: shorter ones, which return to the bias inside the object (a shell): median volume IoU 0.28 with
#: the bound at extent / 100 and 0.68 at one extent (bench/bench_shapes.py's tuning objects, 300
#: points with normals, sizes 1 cm to 1 m); gpis_grasp.fit_shape gives solid estimates without it.
SOLID_LENGTH_SCALE = 1.0


class GPISWarning(UserWarning):
    """Numerical trouble the GP handled itself, e.g. jitter added to a near-singular Gram matrix."""


def _as_2d(name: str, x: ArrayLike, dim: int | None) -> np.ndarray:
    """x as (N, d), one point per row. A flat array is one point of a GP of known dimension d > 1
    and N points of a 1D GP; on an empty GP (dim None) its meaning is ambiguous unless it holds a
    single number, so it is refused."""
    a = real_array(name, x)
    if a.ndim == 1:
        if dim == 1 or (dim is None and a.size == 1):
            a = a.reshape(-1, 1)
        elif dim is None:
            raise ValueError(
                f"{name} has shape {a.shape}: a flat array is ambiguous while the GPIS is empty "
                f"(its dimension is set by the first points): pass {name}.reshape(1, -1) for one "
                f"point in {a.size}D or {name}.reshape(-1, 1) for {a.size} points in 1D"
            )
        elif a.size == dim:
            a = a.reshape(1, -1)
        else:
            raise ValueError(
                f"{name} has shape {a.shape}: expected (N, {dim}) with one point per row, or "
                f"({dim},) for a single point"
            )
    if a.ndim != 2:
        raise ValueError(f"{name} has shape {a.shape}: expected (N, d) with one point per row")
    return np.ascontiguousarray(a)


def _per_point(name: str, x: ArrayLike, n: int) -> np.ndarray:
    a = real_array(name, x)
    if a.ndim == 0:
        return np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{name} has shape {a.shape}: expected a scalar or ({n},)")
    return a.copy()


def _per_axis(name: str, x: ArrayLike, n: int, d: int) -> np.ndarray:
    a = real_array(name, x)
    if a.ndim == 0:
        return np.full((n, d), float(a))
    if a.shape == (n,):
        return np.repeat(a[:, None], d, axis=1)
    if a.shape == (n, d):
        return np.ascontiguousarray(a)
    if n == 1 and a.shape == (d,):  # the per-axis values of a single point
        return np.ascontiguousarray(a.reshape(1, d))
    raise ValueError(f"{name} has shape {a.shape}: expected a scalar, ({n},) or ({n}, {d})")


class _Estimate:
    """What the exact and the sparse GPIS share in Python: warnings re-emitted from the core,
    copy.copy and copy.deepcopy as copy(), the hyperparameters as a tuple for pickling."""

    def _emit_warnings(self) -> None:
        for message in self._take_warnings():
            warnings.warn(message, GPISWarning, stacklevel=3)

    def __copy__(self) -> Any:
        return self.copy()

    def __deepcopy__(self, memo: dict) -> Any:
        return self.copy()

    def _add_arguments(
        self,
        points: ArrayLike,
        normals: ArrayLike | None,
        values: ArrayLike | None,
        value_noise: ArrayLike,
        gradient_noise: ArrayLike,
        point_covariance: ArrayLike | None,
    ) -> tuple:
        """add()'s arguments checked and shaped for the core's _add (names in the errors)."""
        pts = _as_2d("points", points, self.dim or None)
        n, d = pts.shape
        nrm = None if normals is None else _as_2d("normals", normals, d)
        vals = None if values is None else _per_point("values", values, n)
        vn = _per_point("value_noise", value_noise, n)
        gn = _per_axis("gradient_noise", gradient_noise, n, d)
        cov = None
        if point_covariance is not None:
            c = real_array("point_covariance", point_covariance)
            if n == 1 and c.shape in ((d,), (d, d)):  # a single point's covariance
                c = c[None]
            if c.shape == (n, d):
                cov = np.ascontiguousarray(c)
            elif c.shape == (n, d, d):
                cov = np.ascontiguousarray(c.reshape(n, d * d))
            else:
                raise ValueError(
                    f"point_covariance has shape {c.shape}: expected ({n}, {d}) or ({n}, {d}, {d})"
                )
        return pts, nrm, vals, vn, gn, cov

    def _queries(self, queries: ArrayLike) -> np.ndarray:
        """predict()'s queries as (M, d) float64 (a single query may be (d,))."""
        q = queries
        if not (isinstance(q, np.ndarray) and q.ndim == 2 and q.dtype == np.float64):
            q = _as_2d("queries", q, self.dim or None)
        return q

    def _hyperparameter_tuple(self) -> tuple[float, ...]:
        h = self.hyperparameters
        return (
            h.length_scale,
            h.variance,
            h.value_noise_scale,
            h.gradient_noise_scale,
            h.normal_scale,
        )


class GPIS(_Estimate, _core.GPIS):
    """A Gaussian-process implicit surface (paper section II).

    ``GPIS(kernel, prior_mean=1.0, normal_scale=1.0)``: the prior mean is the paper's constant bias
    (1 by default, so that empty space is the prior belief) or any :class:`Potential`, e.g. a fitted
    primitive that the GP then refines. A normal observation asserts grad f = normal_scale * n
    (n normalised): 1 reads f as a signed distance near the surface, as the paper does; for a
    length scale much shorter than the distance over which f should return to its bias, about
    bias / length_scale is consistent with the prior, and fit_hyperparameters() fits it.
    Observations come in with :meth:`add`; each call conditions incrementally.
    """

    def __init__(
        self,
        kernel: _core.Kernel,
        prior_mean: float | _core.Potential = 1.0,
        normal_scale: float = 1.0,
    ) -> None:
        if isinstance(prior_mean, _core.Potential):
            super().__init__(kernel, prior_mean)
        else:
            super().__init__(kernel, real_scalar("prior_mean", prior_mean))
        normal_scale = real_scalar("normal_scale", normal_scale)
        if normal_scale != 1.0:
            self.set_hyperparameters(
                _core.Hyperparameters(kernel.length_scale, kernel.variance, 1.0, 1.0, normal_scale)
            )

    def add(
        self,
        points: ArrayLike,
        normals: ArrayLike | None = None,
        values: ArrayLike | None = None,
        value_noise: ArrayLike = 1e-4,
        gradient_noise: ArrayLike = 1e-2,
        point_covariance: ArrayLike | None = None,
    ) -> GPIS:
        """Condition on N more observations and return self.

        points (N, d), d in {1, 2, 3}; a flat (d,) array is one point once the dimension is known
        (from earlier points or the prior mean), (N,) N points of a 1D GPIS, and an empty GPIS
        refuses a flat array of more than one number (say (1, d) or (N, 1)); normals (N, d) (a
        single point's as (d,)) or None for value-only observations, normalised here (a normal
        observation says grad f = n);
        values (N,) or None for surface points (f = 0); other values give off-surface observations.
        value_noise: scalar or (N,) variances; gradient_noise: scalar, (N,) or (N, d) per-axis
        variances. point_covariance (N, d) (diagonal) or (N, d, d): uncertainty of the point
        positions, entering to first order as extra value noise g^T Sigma g, with g the normal or,
        without one, the current posterior mean gradient (McHutchon & Rasmussen 2011).
        Raises ValueError naming the argument on bad input and keeps the earlier state.
        """
        args = self._add_arguments(
            points, normals, values, value_noise, gradient_noise, point_covariance
        )
        try:
            self._add(*args)
        finally:
            self._emit_warnings()
        return self

    def predict(  # type: ignore[override]
        self,
        queries: ArrayLike,
        gradient: bool = True,
        hessian: bool = False,
        variance: bool = True,
    ) -> Any:
        """Posterior at queries (M, d) (a single query as (d,)): ``.mean`` (M,), ``.gradient``
        (M, d), ``.hessian`` (M, d, d), ``.variance`` (M,); what was not asked for is None."""
        return super().predict(self._queries(queries), gradient, hessian, variance)

    def __repr__(self) -> str:
        n = self.num_observations
        if n:
            with_normals = int(np.count_nonzero(self.observations["has_normal"]))
            size = f"{n} point{'s' if n != 1 else ''} ({with_normals} with normals)"
        else:
            size = "0 points"
        dim = f"dim={self.dim}" if self.dim else "dim unknown"
        h = self.hyperparameters
        scales = "".join(
            f", {k}={_fmt(getattr(h, k))}"
            for k in ("value_noise_scale", "gradient_noise_scale", "normal_scale")
            if getattr(h, k) != 1.0
        )
        return (
            f"{type(self).__name__}({self.kernel!r}, "
            f"prior_mean={_prior_mean_repr(self.prior_mean)}{scales}, {size}, {dim})"
        )

    def copy(self) -> GPIS:
        """An independent copy (the factorisation is copied, not recomputed)."""
        new = type(self).__new__(type(self))
        _core.GPIS.__init__(new, self)
        return new

    def __reduce__(self) -> tuple:
        # Pickles as its kernel, prior mean, hyperparameters and observations (exactly as held,
        # input noise included) and is refitted on loading, so it travels to Dask workers and
        # to disk. A prior-mean potential must itself be picklable.
        obs = {k: np.asarray(v) for k, v in self.observations.items()}
        return (
            _restore_gpis,
            (type(self), self.kernel, self.prior_mean, self._hyperparameter_tuple(), obs),
        )

    def fit_hyperparameters(
        self,
        fit_noise: bool = False,
        fit_variance: bool = False,
        fit_normal_scale: bool = False,
        length_scale_bounds: tuple[float, float] | None = None,
        variance_bounds: tuple[float, float] = (1e-3, 1e3),
        noise_scale_bounds: tuple[float, float] = (1e-3, 1e3),
        normal_scale_bounds: tuple[float, float] = (1e-2, 1e3),
        maxiter: int = 100,
        ftol: float | None = None,
    ) -> Any:
        """Maximise the log marginal likelihood over the kernel's length scale and, when asked,
        its variance, multipliers on the value and gradient noise, and the normal scale, by
        L-BFGS-B in log space with the analytic gradient. Starts from the current
        hyperparameters, keeps the best point found and returns scipy's OptimizeResult
        (``.hyperparameters`` holds the result). length_scale_bounds default to
        [SOLID_LENGTH_SCALE extent, 10 extent] under a constant prior mean and to
        [extent / 100, 10 extent] under a potential, extent being the largest side of the
        observed points' bounding box: the likelihood of surface data prefers length scales over
        which a constant prior mean returns to its bias inside the object (a shell). Every bounds
        pair must be finite with 0 < lo <= hi and maxiter an integer >= 1 (ValueError otherwise).
        ftol: L-BFGS-B stops when an iteration improves the objective by less than this fraction
        of it (scipy's default when None).

        By default only the length scale is fitted. Surface data say nothing about f far from the
        object, and the likelihood, free to trade the variance, the noise and the normal scale
        against the length scale, tends to settle where the mean dips below zero a few length
        scales away from the data (phantom volume) or flattens out (a tiny normal scale). With the
        others fixed at the sensor's noise and the paper's scale (bias 1, unit normals), the
        fitted length scale gives good shapes on objects of 5-25 cm in metres from any start
        (tests/python/test_gpis.py checks it)."""
        from scipy.optimize import minimize

        if isinstance(maxiter, bool) or not isinstance(maxiter, (int, np.integer)) or maxiter < 1:
            raise ValueError(f"maxiter must be an integer >= 1, got {maxiter!r}")
        real = isinstance(ftol, (int, float, np.integer, np.floating)) and not isinstance(
            ftol, bool
        )
        if ftol is not None and not (real and np.isfinite(ftol) and ftol > 0.0):
            raise ValueError(f"ftol must be positive and finite (or None), got {ftol!r}")
        for name, b in (
            ("length_scale_bounds", length_scale_bounds),
            ("variance_bounds", variance_bounds),
            ("noise_scale_bounds", noise_scale_bounds),
            ("normal_scale_bounds", normal_scale_bounds),
        ):
            if b is not None:
                _check_log_bounds(name, b)
        if self.num_observations == 0:
            raise ValueError("fit_hyperparameters needs observations: call add() first")
        h0 = self.hyperparameters
        if length_scale_bounds is None:
            pts = self.observations["points"]
            extent = float(np.max(np.ptp(pts, axis=0))) if len(pts) > 1 else h0.length_scale
            extent = max(extent, 1e-6)
            if isinstance(self.prior_mean, (float, _core.ConstantPotential)):
                # A constant prior mean is negative nowhere: the inside is negative only where
                # it is correlated with the surface data, within about a length scale of them.
                length_scale_bounds = (extent * SOLID_LENGTH_SCALE, extent * 10.0)
            else:
                length_scale_bounds = (extent / 100.0, extent * 10.0)
        names = ["length_scale"] + (["variance"] if fit_variance else [])
        bounds = [length_scale_bounds] + ([variance_bounds] if fit_variance else [])
        if fit_noise:
            names += ["value_noise_scale", "gradient_noise_scale"]
            bounds += [noise_scale_bounds] * 2
        if fit_normal_scale and np.any(self.observations["has_normal"]):
            names.append("normal_scale")
            bounds.append(normal_scale_bounds)
        x0 = np.log([np.clip(getattr(h0, k), *b) for k, b in zip(names, bounds)])
        log_bounds = [(np.log(lo), np.log(hi)) for lo, hi in bounds]
        best = {"f": np.inf, "x": x0}

        def hyper(x: np.ndarray) -> _core.Hyperparameters:
            v = dict(zip(names, np.exp(x)))
            return _core.Hyperparameters(
                v["length_scale"],
                v.get("variance", h0.variance),
                v.get("value_noise_scale", h0.value_noise_scale),
                v.get("gradient_noise_scale", h0.gradient_noise_scale),
                v.get("normal_scale", h0.normal_scale),
            )

        def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
            try:
                self.set_hyperparameters(hyper(x))
            except RuntimeError:
                return 1e300, np.zeros_like(x)
            finally:
                self._take_warnings()  # trial points may need jitter; only the result matters
            f = -self.log_marginal_likelihood()
            full = np.asarray(self.log_marginal_likelihood_gradient())
            g = -full[[ALL_HYPERPARAMETERS.index(k) for k in names]]
            if f < best["f"]:
                best.update(f=f, x=x.copy())
            return f, g

        options: dict[str, Any] = {"maxiter": maxiter}
        if ftol is not None:
            options["ftol"] = float(ftol)
        with _numpy_scipy_blas_on_one_thread():
            result = minimize(
                objective, x0, jac=True, method="L-BFGS-B", bounds=log_bounds, options=options
            )
        if not np.isfinite(best["f"]):  # no trial point could be factorised
            self.set_hyperparameters(h0)
            self._take_warnings()
            bad = ", ".join(f"{k} in [{lo:.3g}, {hi:.3g}]" for k, (lo, hi) in zip(names, bounds))
            raise ValueError(
                f"fit_hyperparameters found no hyperparameters with a positive definite Gram "
                f"matrix within the bounds ({bad}); the GPIS keeps its hyperparameters"
            )
        self.set_hyperparameters(hyper(best["x"]))
        self._emit_warnings()
        result.hyperparameters = self.hyperparameters
        return result


def _numpy_scipy_blas_on_one_thread() -> Any:
    """A threadpoolctl context with numpy's and scipy's own BLAS (the libraries their wheels ship,
    not the core's) on one thread. Between the core's factorisations L-BFGS-B and the objective
    make small BLAS calls into them, and their thread pools then keep spinning on the cores the
    core's next factorisation needs: fit_shape's hyperparameter fit on 300 points took 1.3-3 x as
    long with them free (a shared 2-core machine; the same evaluations and result)."""
    import scipy
    from threadpoolctl import ThreadpoolController

    roots = [str(Path(m.__file__).resolve().parent) for m in (np, scipy)]
    roots += [r + ".libs" for r in roots]
    controller = ThreadpoolController()
    own = [
        lib.filepath
        for lib in controller.lib_controllers
        if lib.user_api == "blas" and str(Path(lib.filepath).resolve()).startswith(tuple(roots))
    ]
    return controller.select(filepath=own).limit(limits=1)


def _check_log_bounds(name: str, bounds: Any) -> None:
    """Optimiser bounds (lo, hi) searched in log space: finite with 0 < lo <= hi."""
    b = real_array(name, bounds)
    if b.shape != (2,):
        raise ValueError(f"{name} has shape {b.shape}: expected (lo, hi)")
    lo, hi = float(b[0]), float(b[1])
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
        raise ValueError(
            f"{name} is ({lo!r}, {hi!r}): expected finite bounds with 0 < lo <= hi "
            "(they are searched in log space)"
        )


def _fmt(x: float) -> str:
    """A hyperparameter for people: 4 significant digits, 0.05 rather than 0.050000."""
    return f"{x:.4g}"


def _prior_mean_repr(prior_mean: Any) -> str:
    if isinstance(prior_mean, float):
        return repr(prior_mean)
    if isinstance(prior_mean, _core.ConstantPotential):
        return f"ConstantPotential(dim={prior_mean.dim()}, value={_fmt(prior_mean.value)})"
    r = repr(prior_mean)
    # A bound class without a repr of its own shows an address: its class name says more.
    return type(prior_mean).__name__ if r.startswith("<") else r


def _restore_gpis(
    cls: type, kernel: _core.Kernel, prior_mean: Any, hyper: tuple, obs: dict
) -> GPIS:
    gp = cls(kernel, prior_mean)
    gp.set_hyperparameters(_core.Hyperparameters(*hyper))
    if len(obs["points"]):
        gp._add_observations(
            np.ascontiguousarray(obs["points"]),
            np.ascontiguousarray(obs["normals"]),
            np.asarray(obs["has_normal"], dtype=np.int32),
            obs["values"],
            obs["value_noise"],
            np.ascontiguousarray(obs["gradient_noise"]),
            obs["input_noise"],
        )
        gp._emit_warnings()
    return gp


def sample_prior_shape(
    kernel: _core.Kernel,
    bounds: ArrayLike,
    n_points: int = 20,
    rng: np.random.Generator | int | None = None,
    prior_mean: float = 1.0,
    noise: float = 1e-6,
) -> GPIS:
    """A random object from the GP shape prior (paper Fig. 4 and section IV-A).

    Draws n_points uniformly in the box bounds = [[lo_1 .. lo_d], [hi_1 .. hi_d]], and conditions
    sequentially on values drawn from the current posterior at each (with tiny noise), so the result
    is one exact sample of the prior at those points; the returned GPIS's mean is the random
    potential, its zero level set the random shape (possibly empty or touching the box).
    """
    b = real_array("bounds", bounds)
    if b.ndim != 2 or b.shape[0] != 2 or b.shape[1] not in (1, 2, 3):
        raise ValueError(f"bounds has shape {b.shape}: expected (2, d) with d in {{1, 2, 3}}")
    if not np.all(b[1] > b[0]):
        raise ValueError("bounds must have hi > lo on every axis")
    if n_points < 1:
        raise ValueError(f"n_points must be at least 1, got {n_points}")
    gen = np.random.default_rng(rng)
    gp = GPIS(kernel, prior_mean)
    pts = gen.uniform(b[0], b[1], size=(n_points, b.shape[1]))
    for x in pts:
        if gp.num_observations == 0:
            mean, var = prior_mean, kernel.variance
        else:
            p = gp.predict(x[None, :], gradient=False)
            mean, var = float(p.mean[0]), float(p.variance[0])
        y = gen.normal(mean, np.sqrt(max(var, 0.0) + noise))
        gp.add(x[None, :], values=[y], value_noise=noise)
    return gp
