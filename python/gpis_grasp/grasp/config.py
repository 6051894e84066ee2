"""The configuration of a simulated grasp: typed parts, each defined next to the code that reads
it, and one preset per mode.

- ``perception``: the stereo reading and the shape estimate (:mod:`gpis_grasp.perception`);
- ``fusion``: touches fused into the estimate (:mod:`gpis_grasp.perception`);
- ``tracking``: re-perception of a pushed object (:mod:`gpis_grasp.tracking`);
- ``explore``: touches chosen by the estimate before the grasp
  (:mod:`gpis_grasp.grasp.exploration`);
- ``reach``: the closed loop until the grasp forms (:mod:`gpis_grasp.grasp.phases`);
- ``trigger``: when the grasp has formed (:mod:`gpis_grasp.grasp.phases`);
- ``lift``: squeeze, lift, hold and the success test (:mod:`gpis_grasp.grasp.phases`);
- ``regrasp``: another attempt after one the robot senses failed (:mod:`gpis_grasp.grasp.phases`);
- ``physics``: Bullet's step and solver (:mod:`gpis_grasp.sim`);
- ``record``: shape metrics and replay frames (:mod:`gpis_grasp.grasp.recorder`).

Why each default is what it is: docs/grasp_loop.md.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from gpis_grasp.grasp.exploration import ExploreConfig
from gpis_grasp.grasp.phases import LiftConfig, ReachConfig, RegraspConfig, TriggerConfig
from gpis_grasp.grasp.recorder import RecordConfig
from gpis_grasp.objects import DEFAULT_OBJECT, ObjectLike, SceneObject
from gpis_grasp.perception import FusionConfig, PerceptionConfig
from gpis_grasp.scene import DEFAULT_PLACEMENT, Placement
from gpis_grasp.sim import PhysicsConfig
from gpis_grasp.tracking import TrackerConfig

__all__ = ["CONSTANT_PRIOR_GAINS", "MODES", "MODE_PRESETS", "GraspConfig", "ModePreset"]


@dataclass(frozen=True)
class ModePreset:
    """What a mode sets: which potential the controller follows, and its gains for the physics."""

    #: the shape estimate (:data:`gpis_grasp.perception.ESTIMATES`), or None: the exact shape
    estimate: str | None
    #: the GPIS kernel variance (unless PerceptionConfig.kernel_variance is set)
    kernel_variance: float
    #: ReachGraspController gains over its defaults (the paper's kinematic controller)
    controller_gains: dict[str, Any]
    description: str
    #: the GPIS kernel length scale, m (unless PerceptionConfig.length_scale is set)
    length_scale: float = 0.05


# Gains shared by every mode on the simulated robot: while a finger's pads read less than the
# tactile target, its tip target lies 1 cm (f 0.1) inside the estimated surface, once every tip is
# within f 0.05 of it (the paper: at the surface, close the fingers until the pressure sensors
# indicate contact; together, so that one finger alone does not push the object away). The thumb
# is kept from rolling above the fingers: a hand tilted towards an object with its thumb raised
# puts the thumb's tip on the top rim, and the object slips out in the lift (docs/grasp_loop.md).
_PRESS = {"tip_press": 0.1, "tip_press_near": 0.05, "thumb_height": 1000.0}

#: The gpis mode's gains for the estimate about the constant prior
#: (``cfg.with_parts(**perception.CONSTANT_PRIOR)``), whose zero set lies inside the object: the
#: palm face and finger bases keep 1.5 cm (f 0.15, stiffer) off it, the opposition holds from the
#: start, and the approach tilts towards from above (one view's gradient faces the camera).
CONSTANT_PRIOR_GAINS: dict[str, Any] = {
    **_PRESS,
    "tip_palm_near": 0.0,  # the fingertips do not wait for the palm
    "opposition_floor": 1000.0,
    "object_margin": 0.15,
    "object_collision": 1e4,
    "hand_axis_up": 3.0,
}

#: One preset per mode (docs/grasp_loop.md gives the measurement behind each gain).
MODE_PRESETS: dict[str, ModePreset] = {
    "gpis": ModePreset(
        estimate="gpis",
        # about the view superquadric: the residual is a few mm (f 0.17 at one sd), set by
        # touches over 3 cm
        kernel_variance=0.03,
        length_scale=0.03,
        # the estimate is closed and bounded like the exact shapes: their gains, the fingertips
        # waiting for the palm (f(palm) below 0.4)
        controller_gains={**_PRESS, "tip_palm_near": 0.4},
        description=(
            "a GPIS about a superquadric fitted to one stereo view, refined by every touch"
        ),
    ),
    "primitive": ModePreset(
        estimate="primitive",
        kernel_variance=1.0,
        # the fingertips wait for the palm (their precisions fade in as f(palm) falls below 0.4)
        controller_gains={**_PRESS, "tip_palm_near": 0.4},
        description=(
            "the paper's real-robot mode, a primitive (sphere, upright cylinder or box) fitted "
            "to the stereo points"
        ),
    ),
    "gpis+primitive": ModePreset(
        estimate="gpis+primitive",
        kernel_variance=1e-3,  # the residual about a fitted shape is a few mm
        controller_gains={**_PRESS, "tip_palm_near": 0.4, "hand_axis_up": 3.0},
        description="a GPIS whose prior mean is that primitive, refined by touch",
    ),
    "true-shape": ModePreset(
        estimate=None,
        kernel_variance=1.0,
        controller_gains={**_PRESS, "tip_palm_near": 0.4},
        description="the exact shape, not perception (the upper bound)",
    ),
}
MODES: tuple[str, ...] = tuple(MODE_PRESETS)


@dataclass
class GraspConfig:
    """One simulated grasp: the object, where it stands, the mode, the seed, and the parts."""

    obj: ObjectLike = DEFAULT_OBJECT  #: a name of gpis_grasp.objects.OBJECTS, or an object
    placement: Placement = DEFAULT_PLACEMENT
    mode: str = "gpis"  #: a key of :data:`MODE_PRESETS`
    seed: int = 0  #: of the sensor noise
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    tracking: TrackerConfig = field(default_factory=TrackerConfig)
    explore: ExploreConfig = field(default_factory=ExploreConfig)
    reach: ReachConfig = field(default_factory=ReachConfig)
    trigger: TriggerConfig = field(default_factory=TriggerConfig)
    lift: LiftConfig = field(default_factory=LiftConfig)
    regrasp: RegraspConfig = field(default_factory=RegraspConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    #: ReachGraspController gains over the mode's preset, key by key
    controller_gains: dict = field(default_factory=dict)

    _PARTS = {
        "perception": PerceptionConfig,
        "fusion": FusionConfig,
        "tracking": TrackerConfig,
        "explore": ExploreConfig,
        "reach": ReachConfig,
        "trigger": TriggerConfig,
        "lift": LiftConfig,
        "regrasp": RegraspConfig,
        "physics": PhysicsConfig,
        "record": RecordConfig,
    }

    def __post_init__(self) -> None:
        if self.mode not in MODE_PRESETS:
            raise ValueError(f"GraspConfig.mode is {self.mode!r}, expected one of {MODES}")
        if not isinstance(self.obj, (str, SceneObject)):
            raise ValueError(
                f"GraspConfig.obj must be an object name or a SceneObject, got {self.obj!r}"
            )
        pl = self.placement
        if not all(math.isfinite(v) for v in (pl.x, pl.y, pl.yaw)):
            raise ValueError(f"GraspConfig.placement must be finite, got {pl}")
        for name, kind in self._PARTS.items():
            if not isinstance(getattr(self, name), kind):
                raise ValueError(
                    f"GraspConfig.{name} must be a {kind.__name__}, got "
                    f"{type(getattr(self, name)).__name__}"
                )
        if not isinstance(self.controller_gains, dict):
            raise ValueError("GraspConfig.controller_gains must be a dict of gain names to values")
        n_sub = self.reach.control_dt / self.physics.time_step
        if abs(n_sub - round(n_sub)) > 1e-6 or round(n_sub) < 1:
            raise ValueError(
                f"GraspConfig: reach.control_dt ({self.reach.control_dt}) must be a whole multiple "
                f"of physics.time_step ({self.physics.time_step})"
            )

    @property
    def preset(self) -> ModePreset:
        return MODE_PRESETS[self.mode]

    def gains(self) -> dict[str, Any]:
        """The controller gains of this grasp: the mode's preset, overridden by controller_gains."""
        return {**self.preset.controller_gains, **self.controller_gains}

    def kernel_variance(self) -> float:
        """The GPIS kernel variance: the perception part's if set, else the mode's preset."""
        v = self.perception.kernel_variance
        return self.preset.kernel_variance if v is None else v

    def length_scale(self) -> float:
        """The GPIS kernel length scale (m): the perception part's if set, else the mode's."""
        v = self.perception.length_scale
        return self.preset.length_scale if v is None else v

    @property
    def refit_after_squeeze(self) -> bool:
        """Whether the estimate is fitted anew after the squeeze: the fusion part asks for it, or
        an exploration refits after its touches (the grasp's touches then refit it too)."""
        explored = self.explore.touches > 0 and self.explore.refit
        return self.fusion.refit_after_squeeze or explored

    def with_parts(self, **parts: dict[str, Any]) -> GraspConfig:
        """A copy with fields of parts replaced: ``cfg.with_parts(lift={"hold_time": 1.0})``."""
        unknown = sorted(set(parts) - set(self._PARTS))
        if unknown:
            raise ValueError(f"unknown configuration parts {unknown}; parts: {sorted(self._PARTS)}")
        new = {}
        for name, values in parts.items():
            part = getattr(self, name)
            names = {f.name for f in fields(part)}
            bad = sorted(set(values) - names)
            if bad:
                raise ValueError(
                    f"{type(part).__name__} has no fields {bad}; fields: {sorted(names)}"
                )
            new[name] = replace(part, **values)
        return replace(self, **new)

    def describe(self) -> dict:
        """JSON-ready: every part's fields, the object's description, the placement."""
        obj = self.obj
        d: dict[str, Any] = {
            "obj": obj if isinstance(obj, str) else obj.describe(),
            "placement": {"x": self.placement.x, "y": self.placement.y, "yaw": self.placement.yaw},
            "mode": self.mode,
            "seed": self.seed,
        }
        for name in self._PARTS:
            d[name] = asdict(getattr(self, name))
        d["controller_gains"] = dict(self.controller_gains)
        return d
