"""
gpis-grasp C++ core: Gaussian-process implicit surfaces, robot kinematics, control, simulation
"""
from __future__ import annotations
import collections.abc
import numpy
import numpy.typing
import typing
__all__: list[str] = ['BoxPotential', 'ConstantPotential', 'CylinderPotential', 'GPIS', 'Hyperparameters', 'Kernel', 'Matern52', 'Potential', 'PotentialValues', 'REACH_GRASP_GAIN_NAMES', 'ReachGraspController', 'ReachGraspGains', 'RobotModel', 'ShapeKind', 'ShapePotential', 'SparseGPIS', 'SpherePotential', 'SquaredExponential', 'StepSolver', 'TASK_PARAMETER_NAMES', 'TactilePadSpec', 'TaskParameters', 'TaskVariable', 'ThinPlate', 'TranslatedPotential', 'World', 'WorldOptions', 'potential_profile', 'recycled_memory_bytes', 'release_recycled_memory', 'winding_numbers']
class Kernel:
    """
    A stationary isotropic covariance k(x, x') = variance * psi(|x - x'| / length_scale), with the derivatives gradient observations need.
    """
    def __reduce__(self) -> tuple:
        ...
    def __repr__(self) -> str:
        ...
    def covariance(self, a: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], b: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        Prior covariance K[i, j] = k(a_i, b_j) of values, shape (Na, Nb).
        """
    def joint_covariance(self, points: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], gradients: bool = True) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        Prior joint covariance of [f, grad f] per point, shape (N (1+d), N (1+d)).
        """
    def radial(self, r2: typing.SupportsFloat | typing.SupportsIndex) -> tuple[float, float, float, float]:
        """
        (phi, g1, g2, g3) at squared distance r2: d_a phi = g1 d_a, d_a d_b phi = g1 delta_ab + g2 d_a d_b, and so on (see kernel.hpp).
        """
    def radial_dlog_length_scale(self, r2: typing.SupportsFloat | typing.SupportsIndex) -> tuple[float, float, float]:
        """
        d/dlog(length_scale) of (phi, g1, g2) in the same radial form.
        """
    def with_parameters(self, length_scale: typing.SupportsFloat | typing.SupportsIndex, variance: typing.SupportsFloat | typing.SupportsIndex) -> Kernel:
        """
        A kernel of the same kind with other hyperparameters.
        """
    @property
    def length_scale(self) -> float:
        ...
    @property
    def name(self) -> str:
        ...
    @property
    def variance(self) -> float:
        """
        k(x, x): the prior variance of f.
        """
class SquaredExponential(Kernel):
    """
    The paper's kernel variance * exp(-r^2 / (2 l^2)).
    """
    def __init__(self, length_scale: typing.SupportsFloat | typing.SupportsIndex, variance: typing.SupportsFloat | typing.SupportsIndex = 1.0) -> None:
        ...
class ThinPlate(Kernel):
    """
    Williams & Fitzgibbon's variance (2 r^3 - 3 R r^2 + R^3) / R^3; choose the radius R at least the diameter of the region.
    """
    def __init__(self, radius: typing.SupportsFloat | typing.SupportsIndex, variance: typing.SupportsFloat | typing.SupportsIndex = 1.0) -> None:
        ...
    @property
    def radius(self) -> float:
        ...
class Matern52(Kernel):
    """
    Matern 5/2: variance (1 + a r + a^2 r^2 / 3) exp(-a r), a = sqrt(5) / l.
    """
    def __init__(self, length_scale: typing.SupportsFloat | typing.SupportsIndex, variance: typing.SupportsFloat | typing.SupportsIndex = 1.0) -> None:
        ...
class PotentialValues:
    @property
    def gradient(self) -> typing.Any:
        ...
    @property
    def hessian(self) -> typing.Any:
        ...
    @property
    def value(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
class Potential:
    """
    A scalar potential on R^d: f = 0 on the surface, < 0 inside, > 0 outside. Subclass it in Python by defining dim() and evaluate_batch(points, gradient, hessian).
    """
    def __init__(self) -> None:
        ...
    def dim(self) -> int:
        ...
    def evaluate(self, points: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], gradient: bool = True, hessian: bool = False) -> PotentialValues:
        """
        Value (N,), gradient (N, d) and Hessian (N, d, d) at points (N, d).
        """
class ConstantPotential(Potential):
    """
    f(x) = value everywhere.
    """
    def __init__(self, dim: typing.SupportsInt | typing.SupportsIndex, value: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def value(self) -> float:
        ...
class TranslatedPotential(Potential):
    """
    f(x) = inner(x - offset): a shape estimate moved rigidly by a translation (an object that was pushed). The offset can be set between evaluations; the inner potential is shared, so updates to it (GPIS.add) show through.
    """
    def __init__(self, inner: Potential, offset: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"]) -> None:
        ...
    @property
    def inner(self) -> Potential:
        ...
    @property
    def offset(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @offset.setter
    def offset(self, arg1: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"]) -> None:
        ...
class Hyperparameters:
    def __init__(self, length_scale: typing.SupportsFloat | typing.SupportsIndex, variance: typing.SupportsFloat | typing.SupportsIndex, value_noise_scale: typing.SupportsFloat | typing.SupportsIndex = 1.0, gradient_noise_scale: typing.SupportsFloat | typing.SupportsIndex = 1.0, normal_scale: typing.SupportsFloat | typing.SupportsIndex = 1.0) -> None:
        ...
    def __repr__(self) -> str:
        ...
    @property
    def gradient_noise_scale(self) -> float:
        ...
    @gradient_noise_scale.setter
    def gradient_noise_scale(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def length_scale(self) -> float:
        ...
    @length_scale.setter
    def length_scale(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def normal_scale(self) -> float:
        ...
    @normal_scale.setter
    def normal_scale(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def value_noise_scale(self) -> float:
        ...
    @value_noise_scale.setter
    def value_noise_scale(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def variance(self) -> float:
        ...
    @variance.setter
    def variance(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class GPIS(Potential):
    """
    Gaussian-process implicit surface (C++ core). Use gpis_grasp.GPIS, which adds argument broadcasting, warnings and hyperparameter fitting.
    """
    @typing.overload
    def __init__(self, kernel: Kernel, prior_mean: typing.SupportsFloat | typing.SupportsIndex = 1.0) -> None:
        ...
    @typing.overload
    def __init__(self, kernel: Kernel, prior_mean: Potential) -> None:
        ...
    @typing.overload
    def __init__(self, other: GPIS) -> None:
        """
        A copy of another GPIS.
        """
    def _add(self, points: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], normals: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"] | None, values: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"] | None, value_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], gradient_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], point_covariance: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"] | None) -> None:
        ...
    def _add_observations(self, points: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], normals: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], has_normal: typing.Annotated[numpy.typing.ArrayLike, numpy.int32, "[m, 1]"], values: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], value_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], gradient_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], input_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"]) -> None:
        """
        Conditions on observations as observations() returns them (for restoring a saved GPIS).
        """
    def _take_warnings(self) -> list[str]:
        ...
    def cholesky_factor(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    def log_marginal_likelihood(self) -> float:
        """
        log p(y | X, theta), R&W eq. 2.30.
        """
    def log_marginal_likelihood_gradient(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[5, 1]"]:
        """
        d log p / d(log length_scale, log variance, log value_noise_scale, log gradient_noise_scale, log normal_scale), R&W eq. 5.9.
        """
    def predict(self, queries: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], gradient: bool = True, hessian: bool = False, variance: bool = True) -> typing.Any:
        """
        Posterior mean (M,), gradient (M, d), Hessian (M, d, d) and variance (M,) at queries (M, d); what was not asked for is None.
        """
    def set_hyperparameters(self, hyperparameters: Hyperparameters) -> None:
        """
        Refit with other hyperparameters.
        """
    @property
    def alpha(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def dim(self) -> int:
        ...
    @property
    def hyperparameters(self) -> Hyperparameters:
        ...
    @property
    def jitter(self) -> float:
        ...
    @property
    def kernel(self) -> typing.Any:
        ...
    @property
    def num_observations(self) -> int:
        ...
    @property
    def num_unknowns(self) -> int:
        ...
    @property
    def observations(self) -> dict:
        ...
    @property
    def prior_mean(self) -> typing.Any:
        ...
class ShapePotential(Potential):
    """
    An analytic shape: phi(d(x) / scale) on a smooth signed distance-like d (m), 0 on the surface, < 0 inside, -> 1 far away.
    """
    def distances(self, points: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        The smooth distance d (N,) at points (N, 3).
        """
    @property
    def scale(self) -> float:
        ...
    @property
    def smoothing(self) -> float:
        ...
class SpherePotential(ShapePotential):
    """
    A ball of radius at centre.
    """
    def __init__(self, centre: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[3, 1]"], radius: typing.SupportsFloat | typing.SupportsIndex, scale: typing.SupportsFloat | typing.SupportsIndex = 0.1, smoothing: typing.SupportsFloat | typing.SupportsIndex = 0.01) -> None:
        ...
    @property
    def centre(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[3, 1]"]:
        ...
    @property
    def radius(self) -> float:
        ...
class CylinderPotential(ShapePotential):
    """
    An upright (axis world z) cylinder, centre at half height.
    """
    def __init__(self, centre: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[3, 1]"], radius: typing.SupportsFloat | typing.SupportsIndex, height: typing.SupportsFloat | typing.SupportsIndex, scale: typing.SupportsFloat | typing.SupportsIndex = 0.1, smoothing: typing.SupportsFloat | typing.SupportsIndex = 0.005) -> None:
        ...
    @property
    def centre(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[3, 1]"]:
        ...
    @property
    def height(self) -> float:
        ...
    @property
    def radius(self) -> float:
        ...
class BoxPotential(ShapePotential):
    """
    A box of edge lengths size, axes the columns of world_R_box.
    """
    def __init__(self, centre: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[3, 1]"], size: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[3, 1]"], world_R_box: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[3, 3]"] = ..., scale: typing.SupportsFloat | typing.SupportsIndex = 0.1, smoothing: typing.SupportsFloat | typing.SupportsIndex = 0.005) -> None:
        ...
    @property
    def centre(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[3, 1]"]:
        ...
    @property
    def rotation(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[3, 3]"]:
        ...
    @property
    def size(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[3, 1]"]:
        ...
class SparseGPIS(Potential):
    """
    GPIS of local exact GPs on a grid of cells blended by a smooth partition of unity (C++ core). Use gpis_grasp.SparseGPIS, which adds argument broadcasting and warnings.
    """
    @typing.overload
    def __init__(self, kernel: Kernel, prior_mean: typing.SupportsFloat | typing.SupportsIndex = 1.0, cell_size: typing.SupportsFloat | typing.SupportsIndex = 0.0, overlap: typing.SupportsFloat | typing.SupportsIndex = 0.25, margin: typing.SupportsFloat | typing.SupportsIndex = -1.0, origin: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"] | None = None) -> None:
        ...
    @typing.overload
    def __init__(self, kernel: Kernel, prior_mean: Potential, cell_size: typing.SupportsFloat | typing.SupportsIndex = 0.0, overlap: typing.SupportsFloat | typing.SupportsIndex = 0.25, margin: typing.SupportsFloat | typing.SupportsIndex = -1.0, origin: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"] | None = None) -> None:
        ...
    @typing.overload
    def __init__(self, other: SparseGPIS) -> None:
        """
        A copy of another SparseGPIS.
        """
    def _add(self, points: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], normals: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"] | None, values: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"] | None, value_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], gradient_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], point_covariance: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"] | None) -> None:
        ...
    def _add_observations(self, points: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], normals: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], has_normal: typing.Annotated[numpy.typing.ArrayLike, numpy.int32, "[m, 1]"], values: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], value_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], gradient_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], input_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"]) -> None:
        """
        Conditions on observations as observations() returns them (for restoring a saved GPIS).
        """
    def _chosen_grid(self, points: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"]) -> tuple[float, float, float, typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]]:
        """
        The grid (cell_size, overlap, margin, origin) a first add of these points fixes.
        """
    def _coarse_grid(self) -> tuple[float, float, float]:
        """
        The coarse level's (cell_size, overlap, margin) for this GP's grid and hyperparameters (cell_size 0: no coarse level); its thinning voxel is a third of its cell.
        """
    def _take_warnings(self) -> list[str]:
        ...
    def predict(self, queries: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], gradient: bool = True, hessian: bool = False, variance: bool = True) -> typing.Any:
        """
        Posterior mean (M,), gradient (M, d), Hessian (M, d, d) and variance (M,) at queries (M, d); what was not asked for is None.
        """
    def set_hyperparameters(self, hyperparameters: Hyperparameters) -> None:
        """
        Refit every cell with other hyperparameters.
        """
    @property
    def cell_size(self) -> float:
        ...
    @property
    def coarse_cell_size(self) -> float:
        """
        The coarse level's cell edge; 0 when it is not used.
        """
    @property
    def dim(self) -> int:
        ...
    @property
    def hyperparameters(self) -> Hyperparameters:
        ...
    @property
    def jitter(self) -> float:
        ...
    @property
    def kernel(self) -> typing.Any:
        ...
    @property
    def margin(self) -> float:
        ...
    @property
    def max_cell_observations(self) -> int:
        ...
    @property
    def memory_bytes(self) -> int:
        ...
    @property
    def num_cells(self) -> int:
        ...
    @property
    def num_coarse_cells(self) -> int:
        ...
    @property
    def num_observations(self) -> int:
        ...
    @property
    def observations(self) -> dict:
        ...
    @property
    def origin(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"] | None:
        ...
    @property
    def overlap(self) -> float:
        ...
    @property
    def prior_mean(self) -> typing.Any:
        ...
    @property
    def total_cell_observations(self) -> int:
        ...
class RobotModel:
    """
    Immutable kinematic model from a URDF (urdfdom -> KDL tree -> flat pass). q always has num_joints actuated entries; mimic joints follow them.
    """
    @staticmethod
    def from_urdf_file(path: str) -> RobotModel:
        """
        Loads a URDF file (FileNotFoundError if missing, ValueError if malformed).
        """
    @staticmethod
    def from_urdf_string(urdf_xml: str) -> RobotModel:
        """
        Loads URDF text (ValueError if malformed).
        """
    def axis_directions(self, q: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], frames: collections.abc.Sequence[str], axes: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]", "flags.c_contiguous"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]"]:
        """
        World directions (B * F, 3) of axes (F, 3), row f fixed in frames[f].
        """
    def axis_jacobians(self, q: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], frames: collections.abc.Sequence[str], axes: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]", "flags.c_contiguous"]) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]]:
        """
        (world directions (B * F, 3), J_d_q (B * F * 3, n)) of axes (F, 3) fixed in frames.
        """
    def frame_index(self, frame: str) -> int:
        ...
    def frame_poses(self, q: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], frames: collections.abc.Sequence[str]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        world_T_frame for q (B, n) and F frames: (B * F, 16), row-major 4x4 per row.
        """
    def joint_index(self, joint: str) -> int:
        ...
    def point_jacobians(self, q: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], frames: collections.abc.Sequence[str], points: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]", "flags.c_contiguous"]) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]]:
        """
        (world positions (B * F, 3), J_p_q (B * F * 3, n)) of points (F, 3) fixed in frames.
        """
    def point_positions(self, q: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], frames: collections.abc.Sequence[str], points: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]", "flags.c_contiguous"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]"]:
        """
        World positions (B * F, 3) of points (F, 3), row f fixed in frames[f].
        """
    def tree_joint_index(self, joint: str) -> int:
        ...
    @property
    def coupling(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        C (n_tree, n): q_tree = C q + tree_offset (KDL tree joint order).
        """
    @property
    def effort_limits(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        (n,)
        """
    @property
    def frame_names(self) -> list[str]:
        """
        Every link, parent first.
        """
    @property
    def joint_names(self) -> list[str]:
        """
        Actuated joint names in q order.
        """
    @property
    def lower_limits(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        (n,)
        """
    @property
    def name(self) -> str:
        ...
    @property
    def num_joints(self) -> int:
        ...
    @property
    def num_tree_joints(self) -> int:
        ...
    @property
    def tree_offset(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        (n_tree,)
        """
    @property
    def upper_limits(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        (n,)
        """
    @property
    def velocity_limits(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        (n,)
        """
class TaskVariable:
    """
    One task variable at the current q (copies).
    """
    def __init__(self, name: str, y: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], y_target: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], rho: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], J: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"]) -> None:
        """
        A task variable y (d,) with target y_target (d,), precisions rho (d,) >= 0 and Jacobian J (d, n).
        """
    @property
    def J(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        (d, n)
        """
    @property
    def name(self) -> str:
        ...
    @property
    def rho(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def y(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def y_target(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
class StepSolver:
    """
    The per-step operational-space solve of the reach-and-grasp controller for any task variables: the minimiser delta of sum rho (y* - y - J delta)^2 + delta^T W delta + (delta - delta_prev)^T H (delta - delta_prev).
    """
    def __init__(self, n: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def solve(self, tasks: collections.abc.Sequence[TaskVariable], W: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], H: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"] | None = None, delta_prev: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"] | None = None) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        tasks (list of TaskVariable), W (n,) > 0, H (n,) >= 0 or None, delta_prev (n,) or None -> delta (n,).
        """
class ReachGraspGains:
    """
    Precisions and step parameters of the reach-grasp controller.
    """
    def __init__(self) -> None:
        ...
    @property
    def W(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        step penalty W (n,); empty = the original's diag(0.1 0.1 0.2 0.2 0.2 1 1 | 0.1 x 7) for 14 joints
        """
    @W.setter
    def W(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"]) -> None:
        ...
    @property
    def acceleration_weight(self) -> float:
        """
        H = acceleration_weight * W
        """
    @acceleration_weight.setter
    def acceleration_weight(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def dt(self) -> float:
        """
        control period, s
        """
    @dt.setter
    def dt(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def dynamic(self) -> bool:
        """
        the dynamic form: penalise a = delta - delta_prev with H
        """
    @dynamic.setter
    def dynamic(self, arg0: bool) -> None:
        ...
    @property
    def finger_collision(self) -> float:
        """
        per metre
        """
    @finger_collision.setter
    def finger_collision(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def hand_axis(self) -> float:
        """
        precision of the hand axis; not in the original's table, Algorithm 1 makes it prop. to f(palm)
        """
    @hand_axis.setter
    def hand_axis(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def joint_limits(self) -> float:
        """
        precision of the joint-limit hinges
        """
    @joint_limits.setter
    def joint_limits(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def max_step(self) -> float:
        """
        rad per step, uniform scaling of the joint step
        """
    @max_step.setter
    def max_step(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def object_collision(self) -> float:
        """
        per unit of f
        """
    @object_collision.setter
    def object_collision(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def opposition(self) -> float:
        """
        precision of the opposition, times max(f_palm, 0)
        """
    @opposition.setter
    def opposition(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def opposition_floor(self) -> float:
        """
        precision of the opposition that does not fade with f(palm) (the original's table has a constant 1e1; Algorithm 1 prop. to f(palm)): rho = opposition max(f_palm, 0) + opposition_floor. Tuned: 0 leaves the tips above a ball's equator
        """
    @opposition_floor.setter
    def opposition_floor(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def palm_depth(self) -> float:
        """
        f value the palm centre is driven to: the palm precision is palm_position max(f_palm - palm_depth, 0). 0 (the paper): the palm centre stops on the estimated surface; < 0: it goes on into the estimate (towards the object's middle), held off by the palm-face collision points
        """
    @palm_depth.setter
    def palm_depth(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def palm_gradient_ref(self) -> float:
        """
        |grad f| at or above which the palm target takes the full palm_step; below it the step shrinks in proportion, so the palm settles where f has its minimum instead of hopping across it. 0 (the paper): always the full step along the normalised gradient
        """
    @palm_gradient_ref.setter
    def palm_gradient_ref(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def palm_position(self) -> float:
        """
        precision of the palm-centre position
        """
    @palm_position.setter
    def palm_position(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def palm_step(self) -> float:
        """
        m along -n(palm) per step in the palm target
        """
    @palm_step.setter
    def palm_step(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def posture(self) -> float:
        """
        precision of the hand home posture
        """
    @posture.setter
    def posture(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def proximal_alignment(self) -> float:
        """
        precision of the proximal pads' alignment; tuned, the original's 1e3 pulls into a power grasp
        """
    @proximal_alignment.setter
    def proximal_alignment(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def table_collision(self) -> float:
        """
        per metre^2 of hinge; the original's 0.1 let fingers under the table
        """
    @table_collision.setter
    def table_collision(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def tactile(self) -> float:
        """
        precision of the tactile task
        """
    @tactile.setter
    def tactile(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def tactile_near(self) -> float:
        """
        f at a pad below which its tactile precision ramps up
        """
    @tactile_near.setter
    def tactile_near(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def tactile_target(self) -> float:
        """
        pad pressure the tactile task drives to
        """
    @tactile_target.setter
    def tactile_target(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def thumb_height(self) -> float:
        """
        precision of the thumb-height hinge, min(0, <x_palm, e_z> + thumb_rise) -> 0 (x_palm from the thumb to the fingers): a hand tilted towards the object does not roll its thumb above the fingers. 0 (the paper): the roll is free
        """
    @thumb_height.setter
    def thumb_height(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def tip_alignment(self) -> float:
        """
        precision of the tip normals against the surface normal
        """
    @tip_alignment.setter
    def tip_alignment(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def tip_palm_near(self) -> float:
        """
        the fingertips wait for the palm: their surface and alignment precisions are scaled by clip(1 - max(f_palm, 0) / tip_palm_near, 0, 1), so a finger does not reach the object (and push it) while the palm is still far. 0 (the paper): no gating
        """
    @tip_palm_near.setter
    def tip_palm_near(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def tip_press(self) -> float:
        """
        depth (in f) inside the estimated surface of the tip targets while a finger's pads read less than tactile_target (paper: "at the surface close the fingers until the pressure sensors indicate the desired contact"); fades linearly to 0 as the pressure reaches tactile_target. 0 (default): the tips stop on the estimated surface
        """
    @tip_press.setter
    def tip_press(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def tip_press_near(self) -> float:
        """
        the press starts as the farthest tip comes within this f of the surface (the fingers close together: one finger pressing alone pushes the object away)
        """
    @tip_press_near.setter
    def tip_press_near(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def tip_surface(self) -> float:
        """
        precision of the fingertips on the surface
        """
    @tip_surface.setter
    def tip_surface(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class TaskParameters:
    """
    Geometric parameters of the task variables.
    """
    def __init__(self) -> None:
        ...
    @property
    def finger_distance(self) -> float:
        """
        m, minimum distance between tips / ends of different fingers
        """
    @finger_distance.setter
    def finger_distance(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def hand_axis_up(self) -> float:
        """
        the hand axis task measures <z_palm, m>, m = (n + hand_axis_up e_z) / |n + hand_axis_up e_z|, instead of <z_palm, n>: driven to -1, the palm tilts towards approaching from above. 0 (the paper): the surface normal
        """
    @hand_axis_up.setter
    def hand_axis_up(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def joint_limit_margin(self) -> float:
        """
        fraction of each joint's range kept as a margin
        """
    @joint_limit_margin.setter
    def joint_limit_margin(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def object_margin(self) -> float:
        """
        f value below which object-collision points are pushed out
        """
    @object_margin.setter
    def object_margin(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def posture_target(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        (posture_joints,) hand home posture; empty = zeros
        """
    @posture_target.setter
    def posture_target(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"]) -> None:
        ...
    @property
    def table_margin(self) -> float:
        """
        m above the table top (original 0.03: fingers then cannot reach a ball's equator)
        """
    @table_margin.setter
    def table_margin(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def tactile_stiffness(self) -> float:
        """
        pressure per metre of pad motion along its normal (1 / 5 mm)
        """
    @tactile_stiffness.setter
    def tactile_stiffness(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def thumb_opposition(self) -> float:
        """
        weight w of the thumb in the opposition task, y = |z_tip1 + z_tip2 + w z_thumb|^2. 1 (the paper): three equal normals cancel at 120 degrees, the tripod (knuckle near pi/3); 2: the two fingers side by side against the thumb cancel it, the parallel grasp (knuckle near 0)
        """
    @thumb_opposition.setter
    def thumb_opposition(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def thumb_rise(self) -> float:
        """
        the thumb-height task's hinge: <x_palm, e_z> (x from the thumb to the fingers) is kept above -thumb_rise, so the thumb rises above the fingers by at most asin(thumb_rise)
        """
    @thumb_rise.setter
    def thumb_rise(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class ReachGraspController:
    """
    Algorithm 1 (C++). Use gpis_grasp.ReachGraspController.
    """
    @staticmethod
    def default_hand_posture() -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def __init__(self, model: RobotModel, potential: Potential, table_z: typing.SupportsFloat | typing.SupportsIndex, gains: ReachGraspGains, parameters: TaskParameters) -> None:
        ...
    def set_gains(self, gains: ReachGraspGains) -> None:
        """
        Replaces the gains from the next step on; ValueError for a bad gain (the old ones kept).
        """
    def set_potential(self, potential: Potential) -> None:
        ...
    def step(self, q: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], dq: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"] | None = None, pressure: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"] | None = None) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        q (n,), dq (n,) or None, pressure (6,) or None -> joint targets q_next (n,).
        """
    @property
    def dt(self) -> float:
        ...
    @property
    def gains(self) -> ReachGraspGains:
        ...
    @property
    def last_clamp_scale(self) -> float:
        ...
    @property
    def last_delta(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def opposition(self) -> float:
        ...
    @property
    def palm_f(self) -> float:
        ...
    @property
    def point_f(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        f at the first num_potential_points task points.
        """
    @property
    def points(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]"]:
        """
        (P, 3) world positions of the task points: palm, tips, proximal pads, tip pads, object points, finger ends, table points.
        """
    @property
    def table_z(self) -> float:
        ...
    @property
    def tasks(self) -> list[TaskVariable]:
        ...
    @property
    def tip_f(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[3, 1]"]:
        ...
class ShapeKind:
    """
    Members:
    
      Box
    
      Cylinder
    
      Sphere
    
      ConvexHull
    
      Compound
    
      Plane
    """
    Box: typing.ClassVar[ShapeKind]
    Compound: typing.ClassVar[ShapeKind]
    ConvexHull: typing.ClassVar[ShapeKind]
    Cylinder: typing.ClassVar[ShapeKind]
    Plane: typing.ClassVar[ShapeKind]
    Sphere: typing.ClassVar[ShapeKind]
    __members__: typing.ClassVar[dict[str, ShapeKind]]
    @typing.overload
    def __eq__(self, other: ShapeKind) -> bool:
        ...
    @typing.overload
    def __eq__(self, other: typing.Any) -> bool:
        ...
    def __getstate__(self) -> int:
        ...
    def __hash__(self) -> int:
        ...
    def __index__(self) -> int:
        ...
    def __init__(self, value: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __int__(self) -> int:
        ...
    @typing.overload
    def __ne__(self, other: ShapeKind) -> bool:
        ...
    @typing.overload
    def __ne__(self, other: typing.Any) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    def __setstate__(self, state: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __str__(self) -> str:
        ...
    @property
    def name(self) -> str:
        ...
    @property
    def value(self) -> int:
        ...
class WorldOptions:
    """
    Construction options of a simulation World.
    """
    def __init__(self, time_step: typing.SupportsFloat | typing.SupportsIndex = 0.001, gravity: typing.SupportsFloat | typing.SupportsIndex = 9.81, solver_iterations: typing.SupportsInt | typing.SupportsIndex = 25, motor_position_gain: typing.SupportsFloat | typing.SupportsIndex = 0.2, motor_velocity_gain: typing.SupportsFloat | typing.SupportsIndex = 1.0, link_friction: typing.SupportsFloat | typing.SupportsIndex = 1.0, setpoint_acceleration: typing.SupportsFloat | typing.SupportsIndex = 40.0, link_spinning_friction: typing.SupportsFloat | typing.SupportsIndex = 0.005) -> None:
        """
        Defaults: the C++ WorldOptions' (the grasps' physics).
        """
    @property
    def gravity(self) -> float:
        """
        along -z (m/s^2)
        """
    @gravity.setter
    def gravity(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def link_friction(self) -> float:
        ...
    @link_friction.setter
    def link_friction(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def link_spinning_friction(self) -> float:
        """
        torsional friction of the robot's links (m; soft pads), 0: point contacts
        """
    @link_spinning_friction.setter
    def link_spinning_friction(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def motor_position_gain(self) -> float:
        ...
    @motor_position_gain.setter
    def motor_position_gain(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def motor_velocity_gain(self) -> float:
        ...
    @motor_velocity_gain.setter
    def motor_velocity_gain(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def setpoint_acceleration(self) -> float:
        """
        rad/s^2 bound of the motors' set-point profile
        """
    @setpoint_acceleration.setter
    def setpoint_acceleration(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def solver_iterations(self) -> int:
        ...
    @solver_iterations.setter
    def solver_iterations(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def time_step(self) -> float:
        """
        fixed physics step (s), in (0, 1e-3]
        """
    @time_step.setter
    def time_step(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class TactilePadSpec:
    """
    One tactile pad: texels fixed in a URDF link frame.
    """
    def __init__(self, name: str, link: str, positions: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]", "flags.c_contiguous"], normals: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]", "flags.c_contiguous"], active: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], texel_area: typing.SupportsFloat | typing.SupportsIndex = 1.156e-05, full_scale: typing.SupportsFloat | typing.SupportsIndex = 1925000.0, spread: typing.SupportsFloat | typing.SupportsIndex = 0.002, reach: typing.SupportsFloat | typing.SupportsIndex = 0.006) -> None:
        """
        positions, normals (T, 3) in the link frame; active (T,) 0/1; texel_area m^2; full_scale Pa reading 1.0; spread (m) of the contact binning Gaussian; reach (m) of a texel.
        """
    @property
    def active(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def full_scale(self) -> float:
        ...
    @property
    def link(self) -> str:
        ...
    @property
    def name(self) -> str:
        ...
    @property
    def normals(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]"]:
        ...
    @property
    def positions(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]"]:
        ...
    @property
    def texel_area(self) -> float:
        ...
class World:
    """
    Bullet world (double precision): the robot as a btMultiBody from its URDF, bodies, joint motors, tactile pads, batched ray casts. Frames: URDF world.
    """
    @staticmethod
    def from_urdf_file(path: str, options: WorldOptions = ...) -> World:
        ...
    def __init__(self, urdf_xml: str, options: WorldOptions = ...) -> None:
        ...
    def add_box(self, size: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[3, 1]"], world_T_body: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 4]"], mass: typing.SupportsFloat | typing.SupportsIndex, friction: typing.SupportsFloat | typing.SupportsIndex) -> int:
        ...
    def add_convex_compound(self, vertices: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]", "flags.c_contiguous"], part: typing.Annotated[numpy.typing.ArrayLike, numpy.int32, "[m, 1]"], world_T_body: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 4]"], mass: typing.SupportsFloat | typing.SupportsIndex, friction: typing.SupportsFloat | typing.SupportsIndex) -> int:
        ...
    def add_convex_hull(self, vertices: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]", "flags.c_contiguous"], world_T_body: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 4]"], mass: typing.SupportsFloat | typing.SupportsIndex, friction: typing.SupportsFloat | typing.SupportsIndex) -> int:
        ...
    def add_cylinder(self, radius: typing.SupportsFloat | typing.SupportsIndex, height: typing.SupportsFloat | typing.SupportsIndex, world_T_body: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 4]"], mass: typing.SupportsFloat | typing.SupportsIndex, friction: typing.SupportsFloat | typing.SupportsIndex) -> int:
        ...
    def add_ground_plane(self, height: typing.SupportsFloat | typing.SupportsIndex, friction: typing.SupportsFloat | typing.SupportsIndex) -> int:
        ...
    def add_sphere(self, radius: typing.SupportsFloat | typing.SupportsIndex, world_T_body: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 4]"], mass: typing.SupportsFloat | typing.SupportsIndex, friction: typing.SupportsFloat | typing.SupportsIndex) -> int:
        ...
    def body_angular_velocity(self, body: typing.SupportsInt | typing.SupportsIndex) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[3, 1]"]:
        ...
    def body_contact_force(self, body: typing.SupportsInt | typing.SupportsIndex) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[3, 1]"]:
        ...
    def body_kind(self, body: typing.SupportsInt | typing.SupportsIndex) -> ShapeKind:
        ...
    def body_linear_velocity(self, body: typing.SupportsInt | typing.SupportsIndex) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[3, 1]"]:
        ...
    def body_mass(self, body: typing.SupportsInt | typing.SupportsIndex) -> float:
        ...
    def body_pose(self, body: typing.SupportsInt | typing.SupportsIndex) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[4, 4]"]:
        """
        world_T_body (4, 4)
        """
    def contacts(self) -> dict:
        """
        Contact points of the last step: dict of arrays body_a, link_a, body_b, link_b (N,), world_p_a, world_p_b, world_n_b (N, 3), normal_force, distance (N,).
        """
    def joint_motor_torques(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def joint_positions(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def joint_setpoints(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def joint_velocities(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def link_index(self, link: str) -> int:
        ...
    def link_pose(self, link: typing.SupportsInt | typing.SupportsIndex) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[4, 4]"]:
        """
        world_T_link (4, 4)
        """
    def link_poses(self, links: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        (L, 16) row-major world_T_link
        """
    def multibody_joint_positions(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def ray_cast(self, from_points: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]", "flags.c_contiguous"], to_points: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 3]", "flags.c_contiguous"]) -> dict:
        """
        Closest hits of N rays (N, 3) -> (N, 3): dict hit, fraction (N,), world_p, world_n (N, 3), body, link (N,) (-1 where not an object / not a robot link).
        """
    def set_body_pose(self, body: typing.SupportsInt | typing.SupportsIndex, world_T_body: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 4]"]) -> None:
        ...
    def set_body_rolling_friction(self, body: typing.SupportsInt | typing.SupportsIndex, rolling: typing.SupportsFloat | typing.SupportsIndex, spinning: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    def set_joint_positions(self, q: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> None:
        """
        Teleport the robot to q (n,) at rest; motor targets = q.
        """
    def set_joint_targets(self, q_target: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> None:
        """
        Motor position targets (n,), clipped to limits; reached at most at the velocity limits.
        """
    def set_tactile_pads(self, pads: collections.abc.Sequence[TactilePadSpec]) -> None:
        ...
    def step(self, n: typing.SupportsInt | typing.SupportsIndex = 1) -> None:
        """
        Advance n fixed physics steps.
        """
    def tactile(self) -> dict:
        """
        Mean tactile state over the last step() call: pressure (P, T) in [0, 1], force (P,) N, touches (dict: pad, body (K,), world_p, world_n (K, 3), normal_force (K,)).
        """
    @property
    def effort_limits(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def joint_names(self) -> list[str]:
        """
        actuated joints in q order
        """
    @property
    def link_names(self) -> list[str]:
        """
        every URDF link, parent first
        """
    @property
    def lower_limits(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def num_bodies(self) -> int:
        ...
    @property
    def num_joints(self) -> int:
        ...
    @property
    def num_multibody_links(self) -> int:
        ...
    @property
    def num_tactile_pads(self) -> int:
        ...
    @property
    def steps(self) -> int:
        ...
    @property
    def time(self) -> float:
        """
        simulated time (s)
        """
    @property
    def time_step(self) -> float:
        ...
    @property
    def upper_limits(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def velocity_limits(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
def _check_add(points: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], normals: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"] | None, values: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"] | None, value_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], gradient_noise: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], point_covariance: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"] | None) -> None:
    """
    Raises ValueError for what an add of these observations would refuse (nothing is kept).
    """
def _cholesky_lower_inplace(a: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.writeable", "flags.f_contiguous"]) -> int:
    """
    The GP's own Cholesky (LAPACK dpotrf, lower) in place on a Fortran-ordered float64 array; returns LAPACK's info. For benchmarks.
    """
def _set_huge_page_storage(on: bool) -> bool:
    """
    Whether factor storages of 32 MiB or more mapped from now on are advised to transparent huge pages (default True); returns the previous setting. For benchmarks.
    """
def _set_vector_radial_assembly(on: bool) -> bool:
    """
    Whether Gram matrices of factors of 32 MiB or more are assembled with the kernel's vectorised radial functions (default True) rather than scalar ones; returns the previous setting. For benchmarks.
    """
def potential_profile(u: typing.SupportsFloat | typing.SupportsIndex) -> tuple[float, float, float]:
    """
    (phi, dphi/du, d2phi/du2) of phi(u) = 1 - exp(0.5 - 0.5 (u + 1)^2).
    """
def recycled_memory_bytes() -> int:
    """
    Bytes of the Cholesky factor storage that a freed dense GPIS left for the next fit to write into (one storage of at least 32 MiB at most; 0 when none is kept).
    """
def release_recycled_memory() -> int:
    """
    Frees the factor storage kept for the next fit (recycled_memory_bytes()) and returns its bytes. Work that would not fit beside it frees it by itself.
    """
def winding_numbers(points: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], normals: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], areas: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], queries: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
    """
    Generalised winding numbers (M,) at queries (M, 3) of points (N, 3) with outward normals (N, 3), each standing for areas (N,) of surface: about 1 inside a closed, densely sampled surface and 0 outside (Barill et al. 2018).
    """
REACH_GRASP_GAIN_NAMES: tuple = ('dt', 'palm_position', 'palm_step', 'palm_depth', 'palm_gradient_ref', 'hand_axis', 'thumb_height', 'tip_surface', 'tip_palm_near', 'opposition', 'opposition_floor', 'tip_alignment', 'proximal_alignment', 'joint_limits', 'table_collision', 'object_collision', 'finger_collision', 'posture', 'tactile', 'tactile_target', 'tactile_near', 'tip_press', 'tip_press_near', 'max_step', 'dynamic', 'acceleration_weight', 'W')
TASK_PARAMETER_NAMES: tuple = ('joint_limit_margin', 'table_margin', 'object_margin', 'finger_distance', 'tactile_stiffness', 'hand_axis_up', 'thumb_rise', 'thumb_opposition', 'posture_target')
