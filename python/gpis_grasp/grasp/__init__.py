"""The end-to-end grasp of the paper's section IV-B in simulation, with online touch fusion.

``run_grasp(GraspConfig(obj="can", mode="gpis"))`` perceives, estimates, reaches and grasps with
touch fusion, squeezes, lifts, holds and evaluates (:mod:`gpis_grasp.grasp.episode`); the
configuration is made of typed parts (:mod:`gpis_grasp.grasp.config`), with one preset per mode
(:data:`MODE_PRESETS`). With ``explore=ExploreConfig(touches=K)`` the robot first makes K touches
chosen by the estimate (:mod:`gpis_grasp.grasp.exploration`); :func:`run_exploration` makes them
and does not grasp.
"""

from __future__ import annotations

from gpis_grasp.grasp.config import (
    CONSTANT_PRIOR_GAINS,
    MODE_PRESETS,
    MODES,
    GraspConfig,
    ModePreset,
)
from gpis_grasp.grasp.episode import Episode, GraspResult, run_exploration, run_grasp
from gpis_grasp.grasp.exploration import ExploreConfig
from gpis_grasp.grasp.phases import (
    FAILURES,
    LiftConfig,
    ReachConfig,
    RegraspConfig,
    TriggerConfig,
)
from gpis_grasp.grasp.recorder import RecordConfig, Recorder, shape_metric

__all__ = [
    "CONSTANT_PRIOR_GAINS",
    "FAILURES",
    "MODES",
    "MODE_PRESETS",
    "Episode",
    "ExploreConfig",
    "GraspConfig",
    "GraspResult",
    "LiftConfig",
    "ModePreset",
    "ReachConfig",
    "RecordConfig",
    "Recorder",
    "RegraspConfig",
    "TriggerConfig",
    "run_exploration",
    "run_grasp",
    "shape_metric",
]
