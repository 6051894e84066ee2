"""The end-to-end grasp of paper section IV-B in simulation, with online touch fusion.

Pipeline (:func:`run_grasp`):

1. perceive the object with the stereo camera (segmented by body, as the paper's hue threshold
   does, thinned to a few hundred points);
2. build the potential: ``mode="gpis"`` a GPIS conditioned on the stereo points (prior mean 1;
   each point also carries the weak normal "faces the camera", paper section II-C.2);
   ``mode="primitive"`` the paper's real-robot mode, a primitive (sphere, upright cylinder or box)
   fitted to the points by least squares; ``mode="gpis+primitive"`` a GPIS whose prior mean is
   that primitive; ``mode="true-shape"`` the exact shape (not perception: the upper bound that
   separates the controller's and the physics' failures from perception's);
3. run the reach-and-grasp controller (Algorithm 1) in closed loop with the physics: control at
   100 Hz on the measured joint positions, physics at 1 kHz, the pads' pressure fed back; every
   new touch (a contact on a pad farther than ``touch_spacing`` from the touches already used) is
   added to the GPIS as it happens (incremental update; the controller sees the mutated GPIS);
   every ``track_every`` s the camera looks again and the potential follows the object when a
   finger pushed it (:mod:`gpis_grasp.tracking`; touches are fused in the estimate's frame);
4. when the pads' pressure passes the threshold with the thumb and a finger in contact, or with
   the palm centre at the estimated surface (``trigger_share``, ``trigger_palm_near``): hold
   (squeeze the fingers, then hold each finger's targets at most ``squeeze_follow`` beyond where
   it stands), lift the palm 0.15 m along world z by differential IK on the arm, hold 2 s;
   success when the object moved with the hand (<= 2 cm drift relative to the palm) and stands
   at least 0.10 m above the table.

Everything is logged per control step: q, commanded q, every task's y, y* and rho, the pads'
pressure, contacts, the GPIS size, the palm speed, and at a few moments the shape metric of the
current estimate against the true shape and a snapshot for figures and the replay.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

import gpis_grasp as gg
from gpis_grasp import _core
from gpis_grasp.perception import fuse_touches, select_new_touches, stereo_normals  # noqa: F401
from gpis_grasp.robot import load_default_robot
from gpis_grasp.scene import DEFAULT_OBJECT, DEFAULT_PLACEMENT, TABLE_TOP_Z, ObjectSpec, Placement
from gpis_grasp.sim import (
    PAD_ORDER,
    MeshObject,
    Observation,
    Scene,
    build_scene,
    start_posture,
    touch_observations,
)
from gpis_grasp.tracking import ObjectTracker, TrackerConfig

__all__ = [
    "GraspConfig",
    "GraspResult",
    "PHYSICS_GAINS",
    "GPIS_APPROACH_GAINS",
    "GPIS_PHYSICS_GAINS",
    "SHAPE_PHYSICS_GAINS",
    "physics_gains",
    "fit_primitive",
    "make_potential",
    "run_grasp",
    "shape_metric",
]

#: Links drawn in figures and the replay (a polyline per chain).
DRAW_CHAINS: tuple[tuple[str, ...], ...] = (
    (
        "pedestal_link",
        "arm_base_link",
        "arm_1_link",
        "arm_2_link",
        "arm_3_link",
        "arm_4_link",
        "arm_5_link",
        "arm_6_link",
        "arm_7_link",
        "palm_link",
    ),
    ("palm_link", "finger_11_link", "finger_12_link", "finger_13_link", "finger_1_end"),
    ("palm_link", "finger_21_link", "finger_22_link", "finger_23_link", "finger_2_end"),
    ("palm_link", "thumb_1_link", "thumb_2_link", "thumb_3_link", "thumb_end"),
)
#: Per finger (1, 2, thumb): its pads' indices in PAD_ORDER and its flexion joints (proximal,
#: distal).
_FINGERS = (
    (
        (PAD_ORDER.index("finger_13_pad"), PAD_ORDER.index("finger_12_pad")),
        ("finger_12", "finger_13"),
    ),
    (
        (PAD_ORDER.index("finger_23_pad"), PAD_ORDER.index("finger_22_pad")),
        ("finger_22", "finger_23"),
    ),
    ((PAD_ORDER.index("thumb_3_pad"), PAD_ORDER.index("thumb_2_pad")), ("thumb_2", "thumb_3")),
)
#: The six flexion joints the squeeze closes (every finger's proximal and distal joint).
_HAND_FLEXION = tuple(j for _, joints in _FINGERS for j in joints)


#: Controller gains for the physics (passed to ReachGraspController over its kinematic defaults).
#: tip_press: while a finger's pads read less than tactile_target, its tip target lies 1 cm (f 0.1)
#: inside the estimated surface, once every tip is within f 0.05 of it (the paper: at the surface,
#: close the fingers until the pressure sensors indicate contact; together, so that one finger
#: alone does not push the object away). Measured (seed 2011, 27 placements each, see README):
#: gpis 22/81 -> 29/81, primitive 66/81 -> 67/81.
PHYSICS_GAINS: dict[str, Any] = {"tip_press": 0.1, "tip_press_near": 0.05}
#: Added for a GPIS about the constant bias (mode "gpis"): the default construction's zero set
#: lies inside the object, so the palm face and finger bases keep 1.5 cm (f 0.15, stiffer) off the
#: estimate instead of 5 mm, and the opposition holds from the start (gpis 29/81 -> 35/81, and
#: 55 -> 62/81 with the palm-near trigger; in primitive mode the same gains measured 64/81, so
#: they are not used there, nor in "gpis+primitive", whose estimate is closed from the start).
GPIS_PHYSICS_GAINS: dict[str, Any] = {
    "opposition_floor": 1000.0,
    "object_margin": 0.15,
    "object_collision": 1e4,
}
#: Added for both GPIS modes ("gpis", "gpis+primitive"): the hand axis aligns with -(n + 3 e_z)
#: normalised instead of -n. The estimate of one stereo view is open at the back and its
#: gradient faces the camera, so the palm came in from the side, tilted about 25 degrees down,
#: and the thumb ended on top of the object pressing it down with 15-20 N while the other two
#: fingers pinched it (most of the grasps that shifted 2-4 cm in the hand during the lift);
#: tilted towards approaching from above, the hand grasps as it does on the closed primitive.
#: Measured (81 grasps, README), seeds 2011 / 2012: gpis 63 -> 74 / 59 -> 78 with the squeeze of
#: 0.25 (1: 70, 2: 74, 5: 75 / 76, 10: 74); gpis+primitive 73 -> 76 / 71 -> 72 with the squeeze
#: of 0.2 (can 23 -> 27 / 24 -> 27, box 23 -> 22 / 20 -> 18); in primitive and true-shape mode
#: 78 -> 77 and 79 -> 78 (the hand already comes from above there), so not used there.
GPIS_APPROACH_GAINS: dict[str, Any] = {"hand_axis_up": 3.0}


#: Added for analytic potentials (modes "primitive", "true-shape"): the fingertips wait for the
#: palm (their precisions fade in as f(palm) falls below 0.4), so a finger reaching ahead of the
#: palm does not hit the object first and push it away. Measured (seed 2011, 27 placements each,
#: see README): primitive ball/can/box 24/25/18 -> 27/25/19, true shape 24/24/19 -> 27/27/18
#: (0.3 and 0.5 measured 69/81 and 68/81 in primitive mode); in mode "gpis" (0.5) it measured
#: 35/81 -> 24/81 (before touches the estimate's zero set is not closed behind the object), so
#: it is not used there.
SHAPE_PHYSICS_GAINS: dict[str, Any] = {"tip_palm_near": 0.4}


def physics_gains(mode: str) -> dict[str, Any]:
    """The default controller gains for the simulated robot in a mode (:data:`PHYSICS_GAINS`, plus
    :data:`GPIS_PHYSICS_GAINS` for a GPIS about a constant bias (mode "gpis"),
    :data:`SHAPE_PHYSICS_GAINS` for an analytic shape or a GPIS about one ("gpis+primitive": a
    closed shape from the start), and :data:`GPIS_APPROACH_GAINS` for both GPIS modes);
    GraspConfig.controller_gains overrides them key by key."""
    extra = GPIS_PHYSICS_GAINS if mode == "gpis" else SHAPE_PHYSICS_GAINS
    approach = GPIS_APPROACH_GAINS if mode in ("gpis", "gpis+primitive") else {}
    return {**PHYSICS_GAINS, **extra, **approach}


@dataclass
class GraspConfig:
    """Parameters of one grasp run (defaults: the issue's)."""

    obj: str | ObjectSpec | MeshObject = DEFAULT_OBJECT
    placement: Placement = DEFAULT_PLACEMENT
    mode: str = "gpis"  #: "gpis", "primitive", "gpis+primitive" or "true-shape" (the upper bound)
    seed: int = 0
    perception_noise: bool = True
    stereo_points: int = 250
    length_scale: float = 0.05  #: GPIS kernel length scale (m)
    #: GPIS kernel signal variance (f^2), the scale of the residual about the prior mean; None:
    #: 1 about the constant bias (mode "gpis"), 1e-3 about a fitted primitive ("gpis+primitive":
    #: with 1, the stereo points' depth scatter, all at f = 0, cancels the primitive's slope at
    #: the surface (|grad f| 9.8 -> 0.1 on a test sphere with 2 mm noise) and the mode measured
    #: 17/81 in experiment B; 1e-2 with GPIS_PHYSICS_GAINS: 60/81; 1e-3 with SHAPE_PHYSICS_GAINS:
    #: 67/81)
    kernel_variance: float | None = None
    normal_scale: float = 10.0  #: grad f = normal_scale * n: f rises ~1 over 10 cm, as the bias
    #: std of weak "faces the camera" normals for the stereo points, or None for value-only points
    stereo_normal_sigma: float | None = None
    touch_sigma: float = 5e-4  #: m
    touch_normal_sigma: float = 0.05
    touch_spacing: float = 0.008  #: a touch is new when this far from every touch used (m)
    # -- perception (gpis_grasp.perception): defaults = the old construction (the controller is
    # tuned on it); perception.TRUSTED_PERCEPTION switches on the measured better estimate --
    #: mode "gpis": the GPIS prior mean, "constant" (1) or "sphere" (perception.sphere_prior)
    prior_mean: str = "constant"
    #: GPIS modes: project each stereo point onto the plane of its this many nearest points
    #: (perception.smooth_points; 0: off). Raises the perceived similarity (7 placements each,
    #: median ball 0.20 -> 0.48, can 0.16 -> 0.32, box 0.04 -> 0.06 with 12) but measured fewer
    #: grasps in experiment B (gpis 33/81 -> 28/81 with 20), so it is off by default
    stereo_smoothing: int = 0
    stereo_free_space: bool = False  #: free-space observations along the stereo rays
    stereo_free_distances: tuple[float, ...] = (0.02, 0.04, 0.08)  #: m before each hit
    stereo_free_cos: float = 0.7  #: f = normal_scale * d * this (the unknown incidence angle)
    stereo_free_cap: float = 0.9  #: free-space values stay below the bias 1
    stereo_free_rel: float = 0.3  #: free-space value std: normal_scale * (depth sigma + rel * d)
    stereo_free_every: int = 2  #: every n-th stereo ray gets free-space points
    table_free_space: bool = False  #: a layer of free-space points below the table top
    table_depth: float = 0.02  #: m below the table top
    table_margin: float = 0.06  #: m around the stereo points' footprint
    table_spacing: float = 0.02  #: m grid spacing
    table_sigma: float = 0.005  #: m, as a distance (value std normal_scale * this)
    fit_length_scale: bool = False  #: fit the length scale to the stereo data (likelihood)
    length_scale_bounds: tuple[float, float] = (0.02, 0.15)
    touch_value_noise: float = 1e-6  #: value variance of a touch besides its position covariance
    touch_normals: bool = True  #: False: touches as value-zero points only
    touch_normal_noise_factor: float = 1.0  #: inflates the touch normals' std (model mismatch)
    touch_free_space: bool = False  #: the pad's volume outside each touch is free space
    touch_free_distance: float = 0.01  #: m along the normal
    stereo_interior: bool = False  #: completion prior: inside points on the object's guessed axis
    interior_depth: float = 0.5  #: their value: -normal_scale * this * the silhouette half-width
    interior_sigma: float = 0.01  #: m, as a distance (value std normal_scale * this)
    touch_gate: float | None = (
        None  #: drop touches with |f| > this many posterior sd (moved object)
    )
    touch_gate_floor: float = 0.05  #: ... but always accept |f| below this
    stereo_surface_offset: float = (
        0.0  #: m: stereo points get f = normal_scale * this (shrinks the estimate)
    )
    reach_timeout: float = 15.0  #: s of controller time before giving up
    #: Object tracking while reaching (gpis_grasp.tracking): every track_every s the stereo camera
    #: looks again at a region of interest around the estimate, and the controller's potential
    #: follows the object's translation in the table plane (a finger pushed it); math.inf: off.
    #: Every 0.1 s measured the same (gpis 63, primitive 77, true shape 78) at twice the cost
    #: (before hand_axis_up; with it, gpis measured 74 with tracking and 70 without)
    track_every: float = 0.2
    track_points: int = TrackerConfig.points  #: stereo points per look
    #: m: smaller changes of the fitted translation are not followed. A few mm are the fit's noise
    #: on a GPIS of one view; a push of 1-2 cm the closing hand absorbs, while following it makes
    #: the hand chase the object it pushes. Measured (81 grasps per mode, README), with 150
    #: points per look: 0.004: gpis 62, primitive 75, true shape 80; 0.01: 63, 75, 78; 0.015: 60,
    #: 78, 76; 0.02: 60, 78, 79; with these defaults: 62, 77, 78 (no tracking: 62, 75, 77), all
    #: with point contacts; with the soft-finger contacts (sim): 63, 78, 79. A change this small
    #: moves a mode by about 3 of 81: the closed loop is chaotic
    track_deadband: float = TrackerConfig.deadband
    #: Pressure control on the position-controlled hand (paper: "at the surface, close the fingers
    #: until the pressure sensors indicate the desired contact"): once every tip is within f <
    #: close_near of the surface, each finger whose pads read less than close_pressure gets its
    #: flexion targets moved further closed at close_rate (rad/s), up to close_max; the joint
    #: motors then press with the offset's torque. 0 disables it.
    close_rate: float = (
        0.0  #: off: +1/27 box in primitive mode, -9/27 can in gpis mode (phantom surface)
    )
    close_near: float = 0.06
    close_pressure: float = 0.02
    close_max: float = 0.6
    pressure_threshold: float = 0.04  #: total of the six pads' readings that triggers the lift
    #: ... with the thumb and one finger each reading at least this share of it (0: the total alone)
    trigger_share: float = 0.25
    #: ... or, whatever the share, once f at the palm centre is below this (-inf: never). The
    #: palm at the estimated surface means the hand is around the object: the squeeze closes the
    #: fingers that do not touch yet, instead of one finger pushing the object while the others
    #: search. Measured (seed 2011, 27 placements each, README): gpis 33 -> 62/81, primitive
    #: 71 -> 75/81, true shape 72 -> 77/81 (0.05: gpis 62, 0.15: gpis 58 and true shape 76,
    #: 0.2: 58 and 71; share 0 alone, the paper's total: 59 and 66, early touches lift too soon)
    trigger_palm_near: float = 0.1
    #: rad added to the flexion joints' targets for the squeeze: it closes the fingers that do not
    #: touch yet. A blocked motor presses at its torque limit whatever the offset; what is left of
    #: the offset once a finger is blocked bounds how far it follows an object that moves in the
    #: hand (a larger one squeezes it out like soap), and :attr:`squeeze_follow` bounds that for
    #: the lift and the hold. Measured (81 grasps per mode, seeds 2011 / 2012, README, before
    #: squeeze_follow; gpis+primitive before it took hand_axis_up): 0.25: gpis 74 / 78,
    #: gpis+primitive 72 / 71, primitive 78 / 76, true shape 79 / 78; 0.2: 78 / 78, 73 / 71, 78 /
    #: 75, 78 / 78; 0.15 (seed 2011): 78, 73, 78, 77; 0.1: 63, 72, 74, 81; 0.4 (an earlier tree):
    #: gpis 60
    squeeze: float = 0.2
    squeeze_time: float = 0.4
    #: rad: after the squeeze, each flexion joint's target is held at most this far beyond where
    #: the joint stands (math.inf: the squeeze's whole offset stays). A finger blocked by the
    #: object still presses at its motor's torque limit, but it can follow the object only this
    #: far. Every blocked finger presses at its limit, and on a box (flat faces: the contact
    #: normals do not turn as it moves) those forces do not balance: once the table stops holding
    #: it, the stronger fingers push the box through the grasp, the weaker one giving way, until
    #: the squeeze's offset runs out (gpis box 14, seed 2011: the proximal joints of finger 1 and
    #: the thumb closed 0.17 rad in the lift, finger 2's opened 0.16, the box turned 37 degrees in
    #: the hand, drift 18 mm). Measured (81 grasps per mode, seeds 2011 / 2012 / 2013, README):
    #: 0.08: gpis 80 / 80 / 81 (box 27 / 26 / 27), gpis+primitive 75 / 73 / 77, primitive 78 /
    #: 77 / 77, true shape 80 / 78 / 78; inf: 78 / 78 / 79 (box 25 / 25 / 26), 76 / 72 / 76, 78 /
    #: 75 / 79, 78 / 78 / 77; gpis box with 0.03, 0.06, 0.1, 0.15: 25 / 21 / 25, 26 / 26 / 26,
    #: 26 / 26 / 27, 26 / 26 / 27 (an earlier tree, squeeze 0.25, true shape: 0.02: 73, 0: the
    #: grip is lost, 29)
    squeeze_follow: float = 0.08
    lift_height: float = 0.15
    lift_time: float = 1.5
    hold_time: float = 2.0
    max_drift: float = 0.02
    min_height: float = 0.10
    control_dt: float = 0.01
    physics_dt: float = 1e-3
    solver_iterations: int = 25
    setpoint_acceleration: float = 40.0
    #: s between shape-metric evaluations, and at every touch batch; math.inf: only when perceived
    #: and at the grasp (the metric is evaluation, not part of the robot's loop)
    metric_every: float = 1.0
    metric_resolution: int = 24
    snapshot_every: float = 0.25  #: s between replay frames
    capture_estimates: bool = False  #: keep the estimate's zero level set at each metric moment
    #: overrides of :func:`physics_gains` (cfg.mode), key by key
    controller_gains: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        # A NaN anywhere would run a grasp that means nothing; name the field instead.
        for f in fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            if any(isinstance(x, float) and math.isnan(x) for x in vals):
                raise ValueError(f"GraspConfig.{f.name} is NaN")
        pl = self.placement
        if not all(math.isfinite(v) for v in (pl.x, pl.y, pl.yaw)):
            raise ValueError(f"GraspConfig.placement must be finite, got {pl}")
        if not self.squeeze_follow >= 0:
            raise ValueError(
                f"GraspConfig.squeeze_follow must be >= 0 (inf: off), got {self.squeeze_follow!r}"
            )
        for name in ("control_dt", "physics_dt", "pressure_threshold", "reach_timeout"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"GraspConfig.{name} must be positive and finite, got {v!r}")
        if not self.track_every > 0:
            raise ValueError(
                f"GraspConfig.track_every must be positive (inf: off), got {self.track_every!r}"
            )
        if not (
            self.track_points >= 1
            and math.isfinite(self.track_deadband)
            and self.track_deadband >= 0
        ):
            raise ValueError(
                "GraspConfig.track_points must be >= 1 and track_deadband finite and >= 0, got "
                f"{self.track_points!r}, {self.track_deadband!r}"
            )

    def describe(self) -> dict:
        d = asdict(self)
        d["obj"] = (
            self.obj if isinstance(self.obj, str) else getattr(self.obj, "name", str(self.obj))
        )
        d["placement"] = {"x": self.placement.x, "y": self.placement.y, "yaw": self.placement.yaw}
        return d


@dataclass
class GraspResult:
    """Outcome, log (arrays over control steps), snapshots and metrics of a grasp run."""

    summary: dict
    log: dict
    snapshots: list
    events: list
    observations: dict
    estimates: list = field(default_factory=list)
    potential: Any = None
    scene: Scene | None = None
    obj: Any = None  #: the ObjectSpec or MeshObject grasped


# ---- potentials ----
def fit_primitive(
    kind: str, points: np.ndarray, table_z: float = TABLE_TOP_Z
) -> tuple[ObjectSpec, Placement]:
    """The paper's real-robot mode: a primitive of the given kind standing on the table, fitted to
    segmented surface points (N, 3) by least squares on the exact signed distance."""
    from scipy.optimize import least_squares

    from gpis_grasp.sim import true_potential

    if len(points) < 5:
        raise ValueError(f"points has {len(points)} rows: too few to fit a {kind}")
    c = points.mean(axis=0)
    top = float(points[:, 2].max())
    h0 = max(top - table_z, 0.02)
    if kind == "ball":
        x0 = [c[0], c[1], 0.5 * h0]

        def unpack(x):
            return ObjectSpec("ball", (abs(x[2]),), 0.1), Placement(x[0], x[1])
    elif kind == "can":
        x0 = [c[0], c[1], 0.03, h0]

        def unpack(x):
            return ObjectSpec("can", (abs(x[2]), abs(x[3])), 0.1), Placement(x[0], x[1])
    elif kind == "box":
        xy = points[:, :2] - c[:2]
        w, v = np.linalg.eigh(xy.T @ xy)
        yaw0 = math.atan2(v[1, -1], v[0, -1])
        x0 = [c[0], c[1], 0.05, 0.05, h0, yaw0]

        def unpack(x):
            return ObjectSpec("box", (abs(x[2]), abs(x[3]), abs(x[4])), 0.1), Placement(
                x[0], x[1], x[5]
            )
    else:
        raise ValueError(f"kind is {kind!r}, expected 'ball', 'can' or 'box'")

    n_dims = {"ball": 1, "can": 2, "box": 3}[kind]
    # A weak pull towards small dimensions: from one viewpoint the far side is unseen, and without
    # it a box could grow away from the camera at no cost; the seen faces pin the rest.
    weight = 0.02 * math.sqrt(len(points))

    def residual(x):
        spec, pl = unpack(x)
        return np.concatenate(
            [true_potential(spec, pl)(points), weight * np.abs(x[2 : 2 + n_dims])]
        )

    lo = np.r_[c[0] - 0.15, c[1] - 0.15, np.full(n_dims, 0.005)]
    hi = np.r_[c[0] + 0.15, c[1] + 0.15, np.full(n_dims, 0.4)]
    if kind == "box":
        lo, hi = np.r_[lo, -10.0], np.r_[hi, 10.0]
    x0 = np.clip(np.array(x0, dtype=float), lo + 1e-9, hi - 1e-9)
    sol = least_squares(residual, x0, loss="soft_l1", f_scale=0.005, bounds=(lo, hi))
    return unpack(sol.x)


def make_potential(cfg: GraspConfig, stereo: Observation, eye: np.ndarray) -> tuple[Any, dict]:
    """The potential for the controller from the stereo observation, per cfg.mode
    (:func:`gpis_grasp.perception.initial_potential`)."""
    from gpis_grasp.perception import initial_potential

    return initial_potential(cfg, stereo, eye)


def shape_metric(potential: Any, scene: Scene, resolution: int = 24) -> dict:
    """The paper's similarity and the volume IoU of the estimate against the true shape at its
    placement (grid over the object's box with a margin)."""
    b = scene.bounds()
    true = scene.true_shape
    return {
        "similarity": float(gg.shape_similarity(true, potential, b, resolution)),
        "iou": float(gg.volume_iou(true, potential, b, resolution)),
    }


# ---- the run ----
def _orientation_error(R: np.ndarray, R0: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) taking R to R0 (world frame), small-angle accurate."""
    E = R0 @ R.T
    return 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])


def _skew(a: np.ndarray) -> np.ndarray:
    """(K, 3, 3) cross-product matrices of the rows of a (K, 3)."""
    S = np.zeros((len(a), 3, 3))
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
    return S - S.transpose(0, 2, 1)


class _Lifter:
    """Differential IK on the arm joints: palm centre up along world z, orientation kept loosely.

    A weighted damped least-squares step per Gauss-Newton pass: position rows weighted 1,
    orientation rows ``orientation_weight`` (a small tilt of a held object costs nothing, a joint
    driven into its limit loses the object); the step cost of each arm joint grows as it nears a
    limit, and the result is clipped to the limits minus a margin, so the commanded palm path is
    one the arm can follow."""

    def __init__(
        self, robot: Any, q: np.ndarray, orientation_weight: float = 0.1, limit_margin: float = 0.05
    ) -> None:
        self.robot = robot
        T = robot.frame_poses(q, "palm_centre")
        self.p0, self.R0 = T[:3, 3].copy(), T[:3, :3].copy()
        self.arm = np.arange(7)
        self.w = np.r_[np.ones(3), np.full(3, orientation_weight)]
        lo, hi = robot.lower_limits[self.arm], robot.upper_limits[self.arm]
        self.lo, self.hi = lo + limit_margin, hi - limit_margin
        self.max_step = 0.01  #: rad per pass
        #: one pass per control step tracks the smooth lift path (<= 1.5 mm per step); the next
        #: step starts from this one's solution
        self.passes = 1

    def target(self, q_ref: np.ndarray, dz: float) -> np.ndarray:
        r = self.robot
        q = q_ref.copy()
        for _ in range(self.passes):  # Gauss-Newton passes per control step
            T = r.frame_poses(q, "palm_centre")
            e = np.concatenate(
                [self.p0 + np.array([0, 0, dz]) - T[:3, 3], _orientation_error(T[:3, :3], self.R0)]
            )
            Jp = r.point_jacobians(q, "palm_centre")[:, self.arm]
            # Angular Jacobian from the axis Jacobians: omega x a_k = dA_k / dq (x, y, z axes).
            Ja = r.axis_jacobians(q, ["palm_centre"] * 3, np.eye(3))[:, :, self.arm]
            A = T[:3, :3].T  # rows: the frame's axes in world
            Jw = 0.5 * np.einsum("kij,kjn->in", _skew(A), Ja)  # 0.5 sum_k a_k x dA_k/dq
            J = np.vstack([Jp, Jw])
            qa = q[self.arm]
            # Step cost rising smoothly within 0.15 rad of a limit (margin excluded).
            room = np.minimum(qa - self.lo, self.hi - qa)
            cost = 1e-3 + 10.0 * np.clip(1.0 - room / 0.15, 0.0, 1.0) ** 2
            Jw_ = J * self.w[:, None]
            dq = np.linalg.solve(Jw_.T @ Jw_ + np.diag(cost), Jw_.T @ (self.w * e))
            dq *= min(
                1.0, self.max_step / max(float(np.abs(dq).max()), 1e-12)
            )  # no null-space jumps
            q[self.arm] = np.clip(qa + dq, self.lo, self.hi)
        return q


def run_grasp(cfg: GraspConfig | None = None, keep_scene: bool = False) -> GraspResult:
    """One grasp: perceive, fit, reach and grasp with touch fusion, lift, hold, evaluate.

    Runs with BLAS and OpenMP limited to one thread: the closed loop is chaotic (a last-bit
    difference in a sum changes a grasp), multi-threaded OpenBLAS and OpenMP sums depend on the
    thread count, and with both thread pools active the results even differed from run to run
    (measured on the demo). One thread makes a seed give the same grasp on every machine; the
    loop's GPIS is small (a few hundred observations), so little speed is lost."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _run_grasp(cfg or GraspConfig(), keep_scene)


def _run_grasp(cfg: GraspConfig, keep_scene: bool) -> GraspResult:
    from gpis_grasp.controller import ReachGraspController

    wall0 = time.perf_counter()
    rng = np.random.default_rng(cfg.seed)
    robot = load_default_robot()
    q0 = start_posture(robot)
    scene = build_scene(
        cfg.obj,
        cfg.placement,
        q0=q0,
        settle_steps=200,
        time_step=cfg.physics_dt,
        solver_iterations=cfg.solver_iterations,
        setpoint_acceleration=cfg.setpoint_acceleration,
    )
    sim = scene.sim
    n_sub = int(round(cfg.control_dt / cfg.physics_dt))
    obj_start = scene.object_pose()

    # 1-2: perceive and fit
    eye = scene.camera.world_T_camera[:3, 3]
    stereo = scene.camera.observe(sim, rng if cfg.perception_noise else None, body=scene.body)
    stereo = stereo.thinned(cfg.stereo_points, rng)
    potential, info = make_potential(cfg, stereo, eye)
    is_gp = isinstance(potential, _core.GPIS)
    tracker = None
    if math.isfinite(cfg.track_every):
        tracker = ObjectTracker(
            potential,
            scene.camera,
            scene.body,
            stereo.points,
            TrackerConfig(points=cfg.track_points, deadband=cfg.track_deadband),
        )
    # its own noise stream: tracking on or off leaves the touches' noise as it was
    track_rng = np.random.default_rng([cfg.seed, 1]) if cfg.perception_noise else None
    gains = {**physics_gains(cfg.mode), **cfg.controller_gains}
    ctrl = ReachGraspController(
        robot,
        tracker.potential if tracker else potential,
        TABLE_TOP_Z,
        dt=cfg.control_dt,
        **gains,
    )

    log: dict[str, list] = {
        k: []
        for k in (
            "t",
            "phase",
            "q",
            "q_cmd",
            "dq",
            "pressure",
            "pad_force",
            "palm_position",
            "object_position",
            "contacts",
            "gpis_size",
            "touches_used",
            "object_offset",
            "tasks",
        )
    }
    snapshots: list[dict] = []
    events: list[dict] = [{"t": 0.0, "event": "perceived", "stereo_points": len(stereo)}]
    used_touches = np.zeros((0, 3))
    first_touch: float | None = None
    metrics: list[dict] = []
    estimates: list[dict] = []

    def offset() -> np.ndarray:
        """(3,) the tracker's estimate of how far the object moved since it was perceived."""
        return tracker.offset if tracker is not None else np.zeros(3)

    def snapshot(tag: str) -> None:
        poses = sim.link_poses()
        snap = {
            "t": sim.time - t_start,
            "tag": tag,
            "links": {n: poses[n][:3, 3].tolist() for chain in DRAW_CHAINS for n in chain},
            "object": scene.object_pose().tolist(),
            # drawn where the controller sees the object (the tracker's offset)
            "touches": (used_touches + offset()).tolist(),
        }
        snapshots.append(snap)

    def metric(tag: str) -> None:
        nonlocal metric_wall
        w0 = time.perf_counter()
        m = shape_metric(potential, scene, cfg.metric_resolution)
        m.update(
            t=sim.time - t_start, tag=tag, gpis_size=int(potential.num_observations) if is_gp else 0
        )
        metrics.append(m)
        if cfg.capture_estimates:
            v, f, _ = gg.zero_level_set(potential, scene.bounds(0.06), 28)
            estimates.append(
                {
                    "t": m["t"],
                    "label": f"{tag}, {m['gpis_size']} obs, similarity {m['similarity']:.2f}",
                    "verts": v + offset(),
                    "faces": f,
                }
            )
        metric_wall += time.perf_counter() - w0

    def fuse(st: Any) -> int:
        """Fuses the new touches of a tactile reading into a GPIS potential; returns how many."""
        nonlocal used_touches
        if not is_gp or not len(st.touch_pads):
            return 0
        obs = touch_observations(
            st,
            rng if cfg.perception_noise else None,
            body=scene.body,
            sigma_point=cfg.touch_sigma,
            sigma_normal=cfg.touch_normal_sigma,
        )
        if tracker is not None:  # the estimate's frame: where the object was perceived
            obs.points = tracker.to_estimate_frame(obs.points)
        sub = select_new_touches(obs, state_forces(st, scene.body), used_touches, cfg.touch_spacing)
        if not len(sub):
            return 0
        added = fuse_touches(potential, sub, cfg)
        used_touches = np.vstack([used_touches, sub.points])
        if added:
            events.append(
                {
                    "t": sim.time - t_start,
                    "event": "touches added",
                    "count": added,
                    "gpis_size": int(potential.num_observations),
                }
            )
        return added

    def note_first_touch(st: Any) -> None:
        """The first contact on a pad (a touch point, or pressure on a texel) is an event."""
        nonlocal first_touch
        if first_touch is None and (len(st.touch_pads) or float(st.totals.sum()) > 0.0):
            first_touch = sim.time - t_start
            events.append({"t": first_touch, "event": "first touch"})
            snapshot("first touch")

    def palm_T_obj() -> np.ndarray:
        """(4, 4) the object's pose in the palm centre's frame (the drift measure)."""
        return np.linalg.inv(sim.link_pose("palm_centre")) @ scene.object_pose()

    def record(phase: str, q_cmd: np.ndarray, st: Any, task_entry: dict | None) -> None:
        log["t"].append(sim.time - t_start)
        log["phase"].append(phase)
        log["q"].append(sim.q())
        log["q_cmd"].append(np.asarray(q_cmd, dtype=float))
        log["dq"].append(sim.dq())
        log["pressure"].append(st.totals)
        log["pad_force"].append(st.force)
        log["palm_position"].append(sim.link_pose("palm_centre")[:3, 3])
        log["object_position"].append(scene.object_pose()[:3, 3])
        log["contacts"].append(int(len(st.touch_pads)))
        log["gpis_size"].append(int(potential.num_observations) if is_gp else 0)
        log["touches_used"].append(len(used_touches))
        log["object_offset"].append(offset())
        log["tasks"].append(task_entry)

    metric_wall = 0.0
    t_start = sim.time
    snapshot("start")
    metric("perceived")
    # 3: reach and grasp in closed loop
    triggered = False
    next_metric, next_snap = cfg.metric_every, cfg.snapshot_every
    next_look = cfg.track_every
    metric_on_touch = math.isfinite(cfg.metric_every) and cfg.metric_every < 1e6
    loop_wall0 = time.perf_counter()
    metric_wall = 0.0  # the perception metric above is setup, not loop
    st = sim.tactile()
    finger_joints = [np.array([robot.joint_index(j) for j in joints]) for _, joints in _FINGERS]
    closing = np.zeros(len(_FINGERS))  # rad added to each finger's flexion targets
    while sim.time - t_start < cfg.reach_timeout:
        q = sim.q()
        q_cmd = ctrl.step(q, sim.dq(), st.totals)
        if cfg.close_rate > 0 and float(np.max(ctrl.tip_f)) < cfg.close_near:
            for k, (pads, _) in enumerate(_FINGERS):
                if st.totals[list(pads)].sum() < cfg.close_pressure:
                    closing[k] = min(closing[k] + cfg.close_rate * cfg.control_dt, cfg.close_max)
        for k, idx_k in enumerate(finger_joints):
            q_cmd[idx_k] += closing[k]
        entry = {k: np.asarray(v).tolist() for k, v in ctrl.log_entry().items()}
        sim.set_targets(q_cmd)
        sim.step(n_sub)
        st = sim.tactile()
        if tracker is not None and sim.time - t_start >= next_look:
            next_look += cfg.track_every
            if tracker.look(sim, track_rng):
                events.append(
                    {
                        "t": sim.time - t_start,
                        "event": "object moved",
                        "offset": tracker.offset.tolist(),
                    }
                )
        added = fuse(st)
        note_first_touch(st)
        record("reach", q_cmd, st, entry)
        if sim.time - t_start >= next_metric or (added and metric_on_touch):
            metric("reach")
            next_metric = sim.time - t_start + cfg.metric_every
        if sim.time - t_start >= next_snap:
            snapshot("reach")
            next_snap += cfg.snapshot_every
        if _grasp_ready(st.totals, cfg, ctrl.palm_f):
            triggered = True
            break
    t_grasp = sim.time - t_start if triggered else float("nan")
    events.append({"t": sim.time - t_start, "event": "grasp" if triggered else "timeout"})
    snapshot("grasp" if triggered else "timeout")
    metric("grasp")

    lifted = {"drift": float("nan"), "hold_drift": float("nan"), "height": float("nan")}
    if triggered:
        # 4: hold (squeeze), lift, hold
        q_hold = sim.q()
        idx = np.concatenate(finger_joints)  # the joints of _HAND_FLEXION, in its order
        q_sq = q_hold.copy()
        q_sq[idx] += cfg.squeeze
        sim.set_targets(q_sq)
        squeeze_touches = 0
        for _ in range(int(round(cfg.squeeze_time / cfg.control_dt))):
            sim.step(n_sub)
            st = sim.tactile()
            # the object still stands where it was seen: its touches refine the GPIS
            squeeze_touches += fuse(st)
            note_first_touch(st)
            record("squeeze", q_sq, st, None)
        if squeeze_touches and math.isfinite(cfg.metric_every):
            metric("squeezed")
        # a blocked finger keeps pressing, but follows the object at most squeeze_follow (sent
        # here too, not only by the lift's steps: with lift_time 0 the hold starts at once)
        q_sq[idx] = np.minimum(q_sq[idx], sim.q()[idx] + cfg.squeeze_follow)
        sim.set_targets(q_sq)
        palm_T_obj0 = palm_T_obj()
        lifter = _Lifter(robot, q_hold)
        q_ref = q_sq.copy()
        steps_lift = int(round(cfg.lift_time / cfg.control_dt))
        for k in range(steps_lift):
            s = (k + 1) / steps_lift
            dz = cfg.lift_height * (3 * s**2 - 2 * s**3)  # smooth start and stop
            q_ref = lifter.target(q_ref, dz)
            q_ref[idx] = q_sq[idx]
            sim.set_targets(q_ref)
            sim.step(n_sub)
            record("lift", q_ref, sim.tactile(), None)
            if sim.time - t_start >= next_snap:
                snapshot("lift")
                next_snap += cfg.snapshot_every
        events.append({"t": sim.time - t_start, "event": "lifted"})
        snapshot("lifted")
        palm_T_obj_lifted = palm_T_obj()
        for _ in range(int(round(cfg.hold_time / cfg.control_dt))):
            sim.step(n_sub)
            record("hold", q_ref, sim.tactile(), None)
            if sim.time - t_start >= next_snap:
                snapshot("hold")
                next_snap += cfg.snapshot_every
        events.append({"t": sim.time - t_start, "event": "held"})
        snapshot("held")
        palm_T_obj1 = palm_T_obj()
        lifted["drift"] = float(np.linalg.norm(palm_T_obj1[:3, 3] - palm_T_obj0[:3, 3]))
        lifted["hold_drift"] = float(np.linalg.norm(palm_T_obj1[:3, 3] - palm_T_obj_lifted[:3, 3]))
        lifted["height"] = float(scene.object_pose()[2, 3] - obj_start[2, 3])
    loop_wall = time.perf_counter() - loop_wall0 - metric_wall
    success = bool(
        triggered and lifted["drift"] <= cfg.max_drift and lifted["height"] >= cfg.min_height
    )
    final = metrics[-1]
    summary = {
        "success": success,
        "grasp_triggered": triggered,
        "time_to_grasp": t_grasp,
        "time_to_first_touch": first_touch if first_touch is not None else float("nan"),
        "touches_used": int(len(used_touches)),
        "gpis_size": int(potential.num_observations) if is_gp else 0,
        "stereo_points": len(stereo),
        #: looks that moved the estimate, and its final offset (m; object tracking)
        "track_moves": tracker.moves if tracker else 0,
        "track_offset": tracker.offset.tolist() if tracker else [0.0, 0.0, 0.0],
        #: m, the object's displacement relative to the palm from the start of the lift to the end
        #: of the hold (the success criterion), and during the hold alone (a grasp that shifted
        #: in the lift and then held still, or one still slipping)
        "drift": lifted["drift"],
        "hold_drift": lifted["hold_drift"],
        "lift_height": lifted["height"],
        "similarity_perceived": metrics[0]["similarity"],
        "similarity_final": final["similarity"],
        "iou_final": final["iou"],
        "simulated_time": sim.time - t_start,
        "object_start": obj_start[:3, 3].tolist(),
        "wall_time": time.perf_counter() - wall0,
        #: wall time of the closed loop (reach, squeeze, lift, hold: physics, control, touch fusion,
        #: logging), without setup, perception and the shape metrics
        "loop_wall_time": loop_wall,
        "config": cfg.describe(),
        **info,
    }
    arrays = {k: (np.array(v) if k not in ("tasks", "phase") else v) for k, v in log.items()}
    arrays["metrics"] = metrics
    return GraspResult(
        summary,
        arrays,
        snapshots,
        events,
        {"stereo": stereo.points, "touches": used_touches},
        estimates,
        potential,
        scene if keep_scene else None,
        scene.obj,
    )


def _grasp_ready(totals: np.ndarray, cfg: GraspConfig, palm_f: float) -> bool:
    """The lift trigger: total pressure past cfg.pressure_threshold, with the thumb and at least
    one finger each reading at least cfg.trigger_share of it (one finger alone would push the
    object away), or with f at the palm centre (palm_f) below cfg.trigger_palm_near (the hand is
    around the object: the squeeze closes the other fingers). trigger_share 0: the total alone
    (the paper)."""
    threshold = cfg.pressure_threshold
    if totals.sum() < threshold:
        return False
    if palm_f < cfg.trigger_palm_near:
        return True
    f1, f2, thumb = (totals[list(pads)].sum() for pads, _ in _FINGERS)
    q = cfg.trigger_share * threshold
    return bool(thumb >= q and max(f1, f2) >= q)


def state_forces(st: Any, body: int) -> np.ndarray:
    """Forces of the touches on `body` above the touch threshold, in touch_observations' order."""
    keep = (st.touch_forces >= 0.05) & (st.touch_bodies == body)
    return st.touch_forces[keep]
