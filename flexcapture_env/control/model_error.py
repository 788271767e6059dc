"""The controller's estimated model: the plant's config with scaled masses and stiffness.

The plant is always the robot config; a controller built with model error uses
``estimated_model(config, mass_scale, stiffness_scale)``, a ``FlexibleSpaceRobot`` of a
``dataclasses.replace``'d config (revalidated on construction) in which

* every mass and rotary inertia is multiplied by ``mass_scale``: base mass and inertia, beam
  mass per length, tip masses, tip inertias and joint armatures (so the whole mass matrix
  scales by it);
* Young's modulus is multiplied by ``stiffness_scale`` (EI and EA, hence the elastic forces and
  the stiffness-proportional damping D = beta K_0, scale by it).

Geometry (lengths, cross-sections, mounting point) is kept: the controller knows the kinematics.
"""
from __future__ import annotations

import dataclasses

from flexcapture_env.config import Config, ModelErrorConfig, RobotConfig
from flexcapture_env.model.robot import FlexibleSpaceRobot

#: Scale factors of the exact model.
EXACT_SCALE = 1.0


def scaled_robot_config(robot: RobotConfig, mass_scale: float = EXACT_SCALE,
                        stiffness_scale: float = EXACT_SCALE) -> RobotConfig:
    """``robot`` with masses/inertias times ``mass_scale`` and Young's modulus times
    ``stiffness_scale``; ValueError (ConfigError) for non-positive factors."""
    for name, value in (("mass_scale", mass_scale), ("stiffness_scale", stiffness_scale)):
        if not value > 0:
            raise ValueError(f"{name} must be > 0, got {value!r}")
    base = dataclasses.replace(
        robot.base,
        mass_kg=robot.base.mass_kg * mass_scale,
        inertia_kgm2=robot.base.inertia_kgm2 * mass_scale,
    )
    links = tuple(
        dataclasses.replace(
            link,
            mass_per_length_kg_m=link.mass_per_length_kg_m * mass_scale,
            tip_mass_kg=link.tip_mass_kg * mass_scale,
            tip_inertia_kgm2=link.tip_inertia_kgm2 * mass_scale,
            joint_armature_kgm2=link.joint_armature_kgm2 * mass_scale,
            youngs_modulus_Pa=link.youngs_modulus_Pa * stiffness_scale,
        )
        for link in robot.links
    )
    return dataclasses.replace(robot, base=base, links=links)


def estimated_model(
    config: Config | RobotConfig,
    mass_scale: float | None = None,
    stiffness_scale: float | None = None,
    n_elements: int | None = None,
) -> FlexibleSpaceRobot:
    """The controller's model of the robot ``config``.

    Scale factors default to ``config.control.model_error`` (a ``Config`` with a control
    section), else to the exact model.

    :param n_elements: elements per link, as for ``FlexibleSpaceRobot`` (keep it equal to the
        plant's so the coordinates match).
    """
    robot = config.robot if isinstance(config, Config) else config
    if not isinstance(robot, RobotConfig):
        raise TypeError(f"config must be a Config or RobotConfig, got {type(config).__name__}")
    error = ModelErrorConfig()
    if isinstance(config, Config) and config.control is not None:
        error = config.control.model_error
    mass = error.mass_scale if mass_scale is None else mass_scale
    stiffness = error.stiffness_scale if stiffness_scale is None else stiffness_scale
    return FlexibleSpaceRobot(scaled_robot_config(robot, mass, stiffness), n_elements=n_elements)
