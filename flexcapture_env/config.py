"""Typed, validated configuration for FlexCapture.

A configuration is a YAML file (or a plain ``dict`` of the same structure) that is turned into a
tree of frozen dataclasses::

    from flexcapture_env.config import load_config

    cfg = load_config("paper_2link")              # packaged config, by name
    cfg = load_config("my_robot.yaml")            # any file, by path
    cfg = load_config({"name": "x", "robot": {...}})
    cfg = load_config("three_link", overrides={"robot": {"geometric_stiffening": False}})

The schema *is* the dataclasses below. Every field is declared with :func:`param`, which attaches
a doc string, an SI unit and an optional constraint (``"positive"``, ``"nonnegative"``, ...). One
recursive function (:func:`_coerce`) checks a value against a type annotation (numbers, bools,
strings, fixed or variable length tuples, optional values, nested dataclasses, tuples of
dataclasses), so adding a section is: write a ``@dataclass(frozen=True)`` subclass of
:class:`Section` whose fields use :func:`param`, then add one field to :class:`Config`.

Validation runs in ``__post_init__`` as well, so ``dataclasses.replace`` (used to build
model-error variants) cannot produce an invalid configuration either; ``Section.replace`` does the
same, checking the changed fields only.

Every error is a :class:`ConfigError` whose message names the offending field by its dotted path
and the source, e.g.::

    paper_2link.yaml: robot.links[0].tip_mass_kg = -1.0: must be >= 0 (kg)
    <dict>: robot.base.masss_kg: unknown key; valid keys: mass_kg, inertia_kgm2, ...

Two models: the top-level key ``model:`` is ``planar`` (the default, so a file without it is
planar) or ``spatial``. :func:`load_config` returns a :class:`Config` for the planar model and a
:class:`SpatialConfig` for the spatial (3D) one, whose robot (:class:`SpatialRobotConfig`) has a
six-DOF base, joints with any axes and offsets (``robot.joints``), and rigid or flexible links
(``robot.links[i].rigid`` / ``.flexible``), each with a tip body (``robot.links[i].tip``)::

    cfg = load_config("seven_dof")                # model: spatial -> SpatialConfig
    cfg.robot.links[2].flexible.GJ_Nm2            # a boom's torsional stiffness
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import importlib.resources
import math
import numbers
import os
import re
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Union

import numpy as np
import yaml

from flexcapture_env import sections
from flexcapture_env.naming import did_you_mean

__all__ = [
    "MODELS",
    "BaseConfig",
    "Config",
    "ConfigError",
    "ControlConfig",
    "CrossSection",
    "FlexibleLinkConfig",
    "LinkConfig",
    "ModelErrorConfig",
    "RigidLinkConfig",
    "RobotConfig",
    "Section",
    "SimulationConfig",
    "SpatialBaseConfig",
    "SpatialConfig",
    "SpatialCrossSection",
    "SpatialJointConfig",
    "SpatialLinkConfig",
    "SpatialRobotConfig",
    "TipBodyConfig",
    "WheelConfig",
    "available_configs",
    "inertia_tensor_problem",
    "load_config",
    "param",
]

#: Source label used for configurations built from a plain ``dict``.
DICT_SOURCE = "<dict>"
#: File suffixes that make a string argument of :func:`load_config` a path.
YAML_SUFFIXES = (".yaml", ".yml")
#: Import path of the package that holds the shipped YAML files (see pyproject.toml).
CONFIG_PACKAGE = "flexcapture_env.configs"
#: Fallback directory of the shipped YAML files when running from a source checkout.
SOURCE_TREE_CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


# --------------------------------------------------------------------------------------------
# Errors
# --------------------------------------------------------------------------------------------
class ConfigError(ValueError):
    """An invalid configuration.

    :param detail: what is wrong, e.g. ``" = -1.0: must be >= 0 (kg)"`` or ``": unknown key ..."``
        (it is appended directly to the path, so it starts with ``" = "`` or ``": "``).
    :param path: dotted path of the offending field, e.g. ``"robot.links[0].tip_mass_kg"``;
        empty for errors about the whole document.
    :param source: file path or ``"<dict>"``; empty while the error travels up the tree.
    """

    def __init__(self, detail: str, path: str = "", source: str = "") -> None:
        self.detail = detail
        self.path = path
        self.source = source
        super().__init__(self._format())

    def _format(self) -> str:
        detail = self.detail if self.path else self.detail.removeprefix(": ")
        body = f"{self.path}{detail}"
        return f"{self.source}: {body}" if self.source else body

    def under(self, parent: str) -> ConfigError:
        """Return a copy whose path is prefixed by ``parent`` (a dotted path, may be empty)."""
        if not parent:
            return self
        if not self.path:
            path = parent
        elif self.path.startswith("["):
            path = f"{parent}{self.path}"
        else:
            path = f"{parent}.{self.path}"
        return ConfigError(self.detail, path, self.source)

    def from_source(self, source: str) -> ConfigError:
        """Return a copy that names ``source`` (file path or ``"<dict>"``)."""
        return ConfigError(self.detail, self.path, source)


# --------------------------------------------------------------------------------------------
# Field metadata
# --------------------------------------------------------------------------------------------
#: Named constraints on scalar values: name -> (predicate, requirement shown in errors).
#: For tuples the constraint applies to every element.
CONSTRAINTS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "positive": (lambda v: v > 0, "must be > 0"),
    "nonnegative": (lambda v: v >= 0, "must be >= 0"),
    "nonempty": (lambda v: len(v.strip()) > 0, "must not be empty"),
}

_META_KEY = "flexcapture"


@dataclasses.dataclass(frozen=True)
class FieldSpec:
    """Schema metadata of one config field.

    :param doc: one-line description.
    :param unit: SI unit (``""`` for dimensionless, flags and names).
    :param constraint: key of :data:`CONSTRAINTS`, or ``None``.
    :param choices: allowed values (for strings), or ``None``.
    :param min_len: minimum number of elements of a variable length tuple.
    :param internal: not part of the file format (not read from, nor written to, a dict).
    """

    doc: str
    unit: str = ""
    constraint: str | None = None
    choices: tuple[Any, ...] | None = None
    min_len: int = 0
    internal: bool = False


def param(
    doc: str,
    unit: str = "",
    constraint: str | None = None,
    *,
    choices: tuple[Any, ...] | None = None,
    min_len: int = 0,
    default: Any = dataclasses.MISSING,
    default_factory: Any = dataclasses.MISSING,
    internal: bool = False,
    compare: bool = True,
) -> Any:
    """Declare a config field (a :func:`dataclasses.field` carrying a :class:`FieldSpec`).

    A field without ``default``/``default_factory`` is a required key.
    """
    if constraint is not None and constraint not in CONSTRAINTS:
        raise ValueError(f"unknown constraint {constraint!r}; known: {', '.join(CONSTRAINTS)}")
    spec = FieldSpec(doc, unit, constraint, choices, min_len, internal)
    return dataclasses.field(
        default=default,
        default_factory=default_factory,
        compare=compare,
        metadata={_META_KEY: spec},
    )


def _spec(field: dataclasses.Field) -> FieldSpec:
    return field.metadata.get(_META_KEY, FieldSpec(doc=""))


def _schema_fields(cls: type) -> tuple[dataclasses.Field, ...]:
    """Fields of a section that belong to the file format (internal ones excluded)."""
    return tuple(f for f in dataclasses.fields(cls) if not _spec(f).internal)


def _has_default(field: dataclasses.Field) -> bool:
    return (
        field.default is not dataclasses.MISSING
        or field.default_factory is not dataclasses.MISSING
    )


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


# --------------------------------------------------------------------------------------------
# The generic validator
# --------------------------------------------------------------------------------------------
def _show(value: Any) -> str:
    """Short representation of a value for error messages (tuples shown as YAML lists)."""
    if isinstance(value, (tuple, np.ndarray)):
        value = list(value)
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _unit_suffix(spec: FieldSpec) -> str:
    return f" ({spec.unit})" if spec.unit else ""


def _is_bool(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_))


def _is_sequence(value: Any) -> bool:
    return isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.ndim == 1)


def _type_error(value: Any, expected: str) -> ConfigError:
    return ConfigError(f" = {_show(value)}: expected {expected}, got {type(value).__name__}")


def _coerce_scalar(value: Any, tp: type, spec: FieldSpec) -> Any:
    """Check a scalar against ``tp`` (float, int, bool, str) and its constraint; normalise it."""
    if tp is float:
        if _is_bool(value) or not isinstance(value, numbers.Real):
            raise _type_error(value, "a number")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f" = {_show(value)}: must be finite{_unit_suffix(spec)}")
    elif tp is int:
        if _is_bool(value) or not isinstance(value, numbers.Integral):
            raise _type_error(value, "an integer")
        value = int(value)
    elif tp is bool:
        if not _is_bool(value):
            raise _type_error(value, "true or false")
        value = bool(value)
    elif tp is str:
        if not isinstance(value, str):
            raise _type_error(value, "a string")
    else:  # pragma: no cover - a schema bug, not a user error
        raise TypeError(f"unsupported config field type {tp!r}")
    if spec.choices is not None and value not in spec.choices:
        allowed = ", ".join(repr(c) for c in spec.choices)
        raise ConfigError(f" = {_show(value)}: must be one of {allowed}")
    if spec.constraint is not None:
        predicate, requirement = CONSTRAINTS[spec.constraint]
        if not predicate(value):
            raise ConfigError(f" = {_show(value)}: {requirement}{_unit_suffix(spec)}")
    return value


def _coerce_tuple(value: Any, args: tuple[Any, ...], spec: FieldSpec) -> tuple[Any, ...]:
    """Check a list/tuple against ``tuple[X, ...]`` or ``tuple[X, Y, Z]``; return a tuple."""
    if not _is_sequence(value):
        raise _type_error(value, "a list")
    variable = len(args) == 2 and args[1] is Ellipsis
    if variable:
        element_types = (args[0],) * len(value)
        if len(value) < spec.min_len:
            raise ConfigError(f" = {_show(value)}: expected at least {spec.min_len} value(s)")
    else:
        element_types = args
        if len(value) != len(args):
            raise ConfigError(f" = {_show(value)}: expected {len(args)} values, got {len(value)}")
    items = []
    for index, (item, item_type) in enumerate(zip(value, element_types)):
        try:
            items.append(_coerce(item, item_type, spec))
        except ConfigError as err:
            raise err.under(f"[{index}]") from None
    return tuple(items)


def _coerce(value: Any, tp: Any, spec: FieldSpec) -> Any:
    """Check ``value`` against the annotation ``tp`` and return the normalised value.

    Supported annotations: ``float`` (ints accepted, bools and strings rejected, finite only),
    ``int``, ``bool``, ``str``, ``X | None``, ``tuple[X, ...]``, ``tuple[X, Y, ...fixed]`` and
    :class:`Section` dataclasses (from a mapping or an instance), arbitrarily nested.
    Raises :class:`ConfigError` with a path relative to ``value``.
    """
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(value, inner, spec)
    if origin is tuple:
        return _coerce_tuple(value, typing.get_args(tp), spec)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if isinstance(value, Mapping):
            return _build_section(tp, value)
        raise _type_error(value, f"a mapping ({tp.__name__})")
    return _coerce_scalar(value, tp, spec)


def _coerce_field(field: dataclasses.Field, value: Any, hints: Mapping[str, Any]) -> Any:
    """:func:`_coerce` of ``value`` for the section field ``field`` (``hints``: its class's type
    hints), the error's path starting at the field's name."""
    try:
        return _coerce(value, hints[field.name], _spec(field))
    except ConfigError as err:
        raise err.under(field.name) from None


def _check_keys(cls: type, data: Mapping[str, Any]) -> None:
    """Reject unknown keys (listing the valid ones) and report missing required keys."""
    valid = cls.valid_keys(data)
    for key in data:
        if key not in valid:
            name = key if isinstance(key, str) else repr(key)
            raise ConfigError(f": unknown key; valid keys: {', '.join(valid)}{did_you_mean(key, valid)}", str(name))
    for field in _schema_fields(cls):
        if field.name not in data and not _has_default(field):
            spec = _spec(field)
            unit = f", {spec.unit}" if spec.unit else ""
            raise ConfigError(f": missing required key ({spec.doc}{unit})", field.name)


def _build_section(cls: type, data: Mapping[str, Any]) -> Any:
    """Build the dataclass ``cls`` from a mapping, validating keys, types and constraints."""
    _check_keys(cls, data)
    hints = _type_hints(cls)
    kwargs: dict[str, Any] = {}
    for field in _schema_fields(cls):
        if field.name in data:
            kwargs[field.name] = _coerce_field(field, data[field.name], hints)
    return cls(**kwargs)


def _to_plain(value: Any) -> Any:
    """Convert a section tree into plain dicts/lists/scalars (the inverse of loading)."""
    if isinstance(value, Section):
        return value.to_dict()
    if isinstance(value, (tuple, list)):
        return [_to_plain(v) for v in value]
    return value


class Section:
    """Mixin for config dataclasses: validation in ``__post_init__`` and ``to_dict``.

    Subclasses are ``@dataclass(frozen=True)`` whose fields are declared with :func:`param`.
    Cross-field checks go in :meth:`_check` (raise :class:`ConfigError` with the field name as
    path); :meth:`valid_keys` may be overridden when the valid keys depend on the data.
    """

    def __post_init__(self) -> None:
        hints = _type_hints(type(self))
        for field in dataclasses.fields(self):
            if not _spec(field).internal:
                object.__setattr__(self, field.name, _coerce_field(field, getattr(self, field.name), hints))
        self._check()

    def _check(self) -> None:
        """Cross-field checks and derived values; override in subclasses."""

    def replace(self, **changes: Any):
        """``dataclasses.replace(self, **changes)`` that checks the changed fields only (the others
        were when this section was built) and then the cross-field checks: the same errors for a
        bad value, ~5 us instead of ~50 (a model-error episode's reset builds six sections)."""
        fields = {f.name: f for f in dataclasses.fields(self)}
        hints = _type_hints(type(self))
        new = copy.copy(self)
        for name, value in changes.items():
            field = fields.get(name)
            if field is None or not field.init:
                raise TypeError(f"{type(self).__name__}.replace() got an unexpected field {name!r}")
            if not _spec(field).internal:
                value = _coerce_field(field, value, hints)
            object.__setattr__(new, name, value)
        new._check()
        return new

    @classmethod
    def valid_keys(cls, data: Mapping[str, Any]) -> tuple[str, ...]:
        """Keys allowed in a mapping for this section (``data`` is the mapping being read)."""
        del data
        return tuple(f.name for f in _schema_fields(cls))

    def to_dict(self) -> dict[str, Any]:
        """Plain ``dict`` (lists, not tuples) that :func:`load_config` reads back to ``self``.

        Optional fields left at ``None`` are omitted.
        """
        current = {f.name: getattr(self, f.name) for f in _schema_fields(type(self))}
        valid = self.valid_keys(current)
        out: dict[str, Any] = {}
        for field in _schema_fields(type(self)):
            value = current[field.name]
            if field.name not in valid or (value is None and field.default is None):
                continue
            out[field.name] = _to_plain(value)
        return out


# --------------------------------------------------------------------------------------------
# The schema
# --------------------------------------------------------------------------------------------
#: Input keys of each cross-section shape.
CROSS_SECTION_INPUTS: dict[str, tuple[str, ...]] = {
    "solid_circle": ("diameter_m",),
    "tube": ("outer_diameter_m", "wall_thickness_m"),
    "custom": ("area_m2", "second_moment_m4"),
}


@dataclasses.dataclass(frozen=True)
class CrossSection(Section):
    """Cross-section of a beam link.

    ``shape`` selects the inputs: ``solid_circle`` -> ``diameter_m``; ``tube`` ->
    ``outer_diameter_m`` and ``wall_thickness_m``; ``custom`` -> ``area_m2`` and
    ``second_moment_m4``. :attr:`area_m2` and :attr:`second_moment_m4` are always available:
    for the circular shapes they are derived (any value passed for them is recomputed), for
    ``custom`` they are the inputs.
    """

    shape: str = param("cross-section shape", choices=tuple(CROSS_SECTION_INPUTS))
    diameter_m: float | None = param("solid circle diameter", "m", "positive", default=None)
    outer_diameter_m: float | None = param("tube outer diameter", "m", "positive", default=None)
    wall_thickness_m: float | None = param("tube wall thickness", "m", "positive", default=None)
    area_m2: float | None = param("cross-section area", "m^2", "positive", default=None)
    second_moment_m4: float | None = param(
        "second moment of area about the bending axis", "m^4", "positive", default=None
    )

    @classmethod
    def valid_keys(cls, data: Mapping[str, Any]) -> tuple[str, ...]:
        """``shape`` plus the inputs of the given shape (all keys if the shape is unknown)."""
        shape = data.get("shape")
        if isinstance(shape, str) and shape in CROSS_SECTION_INPUTS:
            return ("shape", *CROSS_SECTION_INPUTS[shape])
        return super().valid_keys(data)

    @property
    def inner_diameter_m(self) -> float | None:
        """Tube inner diameter (m), ``None`` for other shapes."""
        if self.shape != "tube":
            return None
        return self.outer_diameter_m - 2.0 * self.wall_thickness_m

    def _check(self) -> None:
        inputs = CROSS_SECTION_INPUTS[self.shape]
        for name in inputs:
            if getattr(self, name) is None:
                raise ConfigError(f": missing required key for shape {self.shape!r}", name)
        derived = CROSS_SECTION_INPUTS["custom"]
        for name in self.valid_keys({}):
            if name in ("shape", *inputs, *derived) or getattr(self, name) is None:
                continue
            raise ConfigError(
                f" = {_show(getattr(self, name))}: not used by shape {self.shape!r}"
                f" (its inputs: {', '.join(inputs)})",
                name,
            )
        if self.shape == "solid_circle":
            self._set_derived(self.diameter_m, 0.0)
        elif self.shape == "tube":
            half_outer = self.outer_diameter_m / 2.0
            if self.wall_thickness_m >= half_outer:
                raise ConfigError(
                    f" = {self.wall_thickness_m!r}: must be < outer_diameter_m / 2 = "
                    f"{half_outer!r} (m)",
                    "wall_thickness_m",
                )
            self._set_derived(self.outer_diameter_m, self.inner_diameter_m)

    def _set_derived(self, outer_m: float, inner_m: float) -> None:
        """Annulus area pi (do^2 - di^2) / 4 and second moment pi (do^4 - di^4) / 64."""
        object.__setattr__(self, "area_m2", math.pi * (outer_m**2 - inner_m**2) / 4.0)
        object.__setattr__(self, "second_moment_m4", math.pi * (outer_m**4 - inner_m**4) / 64.0)


@dataclasses.dataclass(frozen=True)
class BaseConfig(Section):
    """Rigid base (satellite) of the free-floating robot, planar model (rotation about z)."""

    mass_kg: float = param("base mass", "kg", "positive")
    inertia_kgm2: float = param("base moment of inertia about z through its centre of mass",
                                "kg m^2", "positive")
    size_m: tuple[float, float, float] = param(
        "base box edge lengths x, y, z (rendering and documentation)", "m", "positive"
    )
    joint1_mount_m: tuple[float, float] = param(
        "joint-1 position in the base frame relative to the base centre of mass", "m"
    )


@dataclasses.dataclass(frozen=True)
class LinkConfig(Section):
    """One flexible link: an Euler-Bernoulli beam with a lumped body at its tip."""

    length_m: float = param("link length (joint to tip)", "m", "positive")
    mass_per_length_kg_m: float = param("distributed beam mass per length", "kg/m", "positive")
    youngs_modulus_Pa: float = param("Young's modulus of the beam material", "Pa", "positive")
    cross_section: CrossSection = param("beam cross-section")
    tip_mass_kg: float = param("lumped mass at the tip (next actuator or hand)", "kg",
                               "nonnegative")
    tip_inertia_kgm2: float = param("rotary inertia of the lumped tip body about z", "kg m^2",
                                    "nonnegative")
    n_elements: int = param("number of beam finite elements", "", "positive", default=1)
    joint_armature_kgm2: float = param(
        "reflected rotor inertia of the motor driving this link's joint (rotor inertia x gear "
        "ratio^2), on the joint coordinate like MuJoCo's armature", "kg m^2", "nonnegative", default=0.0)

    @property
    def EI_Nm2(self) -> float:  # noqa: N802 - engineering symbol
        """Bending stiffness E I (N m^2)."""
        return self.youngs_modulus_Pa * self.cross_section.second_moment_m4

    @property
    def EA_N(self) -> float:  # noqa: N802 - engineering symbol
        """Axial stiffness E A (N)."""
        return self.youngs_modulus_Pa * self.cross_section.area_m2

    @property
    def beam_mass_kg(self) -> float:
        """Distributed mass of the beam, mass_per_length * length (kg), tip body excluded."""
        return self.mass_per_length_kg_m * self.length_m


@dataclasses.dataclass(frozen=True)
class RobotConfig(Section):
    """Free-floating robot: a rigid base and a serial chain of flexible links."""

    base: BaseConfig = param("rigid base")
    links: tuple[LinkConfig, ...] = param("flexible links, from the base outwards", min_len=1)
    geometric_stiffening: bool = param(
        "include the geometric (centrifugal) stiffening of the beams", default=True
    )
    stiffness_damping_s: float = param(
        "stiffness-proportional structural damping coefficient beta, D = beta K", "s",
        "nonnegative", default=0.0,
    )
    initial_joint_angles_rad: tuple[float, ...] = param(
        "initial joint angles, one per link (default all zero)", "rad", default=()
    )

    @property
    def n_links(self) -> int:
        """Number of flexible links (= number of joints)."""
        return len(self.links)

    @property
    def total_mass_kg(self) -> float:
        """Base, beams and tip bodies (kg)."""
        return self.base.mass_kg + sum(link.beam_mass_kg + link.tip_mass_kg for link in self.links)

    def _check(self) -> None:
        angles = self.initial_joint_angles_rad
        if not angles:
            object.__setattr__(self, "initial_joint_angles_rad", (0.0,) * self.n_links)
        elif len(angles) != self.n_links:
            raise ConfigError(
                f" = {_show(angles)}: expected {self.n_links} values (one per link), "
                f"got {len(angles)}",
                "initial_joint_angles_rad",
            )


@dataclasses.dataclass(frozen=True)
class SimulationConfig(Section):
    """Time integration settings."""

    dt_s: float = param("integration time step", "s", "positive", default=1e-3)
    t_final_s: float = param("duration of the demo run", "s", "positive", default=5.0)
    integrator: str = param("the robot's integrator: avf (average vector field, energy-exact) or midpoint "
                            "(projected implicit midpoint, cheaper, dissipative without damping); "
                            "flexcapture_env.sim.stepper", choices=("avf", "midpoint"), default="avf")


@dataclasses.dataclass(frozen=True)
class ModelErrorConfig(Section):
    """Model error of the controller's internal model (the plant stays the robot config).

    The controller's estimated robot is the robot config with every mass and rotary inertia
    (base, beams, tip bodies, joint armatures) multiplied by ``mass_scale`` and Young's modulus (so EI, EA and
    the stiffness-proportional damping) by ``stiffness_scale``; see
    ``flexcapture_env.control.estimated_model``. 1.0 and 1.0: the exact model.
    """

    mass_scale: float = param("factor on every mass and rotary inertia of the controller's model",
                              "", "positive", default=1.0)
    stiffness_scale: float = param("factor on Young's modulus of the controller's model",
                                   "", "positive", default=1.0)


#: Per-joint fields of :class:`ControlConfig`: one value per joint, all of the same length.
CONTROL_PER_JOINT_FIELDS = (
    "joint_kp_1_s2",
    "joint_kd_1_s",
    "torque_limit_Nm",
    "stabilization_kp_1_s2",
    "stabilization_kd_1_s",
    "vibration_damping_Nms_rad",
    "pd_kp_Nm_rad",
    "pd_kd_Nms_rad",
)


@dataclasses.dataclass(frozen=True, kw_only=True)
class ControlConfig(Section):
    """Gains of the baseline controllers (``flexcapture_env.control``; paper section III).

    Joint tracking (computed torque, eq. 12-13): the tracked joint error e = theta_d - y (y the
    rigid-equivalent joint angles, = theta at rest; or theta itself with the paper's law) obeys
    e_dd + K_d e_d + K_p e = 0, diagonal gains per joint. Capture (eq. 17): the hand
    position error e = x_ee - x_d obeys D_pc e_dd + K_dc e_d + K_pc e = F_h (F_h: force on the
    hand), diagonal per Cartesian axis (x, y). Stabilisation (phase 5): the joints are held
    by the computed torque with their own gains, plus a joint damping of the link vibration.
    Per-joint tuples all have the same length, one value per joint of the robot; that they
    match the robot is checked when a controller is built from the config (so a config
    derived by dropping links still loads).
    """

    joint_kp_1_s2: tuple[float, ...] = param(
        "computed-torque stiffness gain K_p per joint (eq. 12)", "1/s^2", "positive", min_len=1)
    joint_kd_1_s: tuple[float, ...] = param(
        "computed-torque damping gain K_d per joint (eq. 12)", "1/s", "positive", min_len=1)
    torque_limit_Nm: tuple[float, ...] = param(
        "actuator torque limit per joint (commands are clipped to +-limit)", "N m", "positive",
        min_len=1)
    capture_inertia_kg: tuple[float, float] = param(
        "capture impedance inertia D_pc per axis x, y (eq. 17)", "kg", "positive")
    capture_damping_Ns_m: tuple[float, float] = param(
        "capture impedance damping K_dc per axis x, y (eq. 17)", "N s/m", "nonnegative")
    capture_stiffness_N_m: tuple[float, float] = param(
        "capture impedance stiffness K_pc per axis x, y (eq. 17)", "N/m", "nonnegative")
    null_space_damping_1_s: float = param(
        "joint-rate damping in the null space of the hand task (redundant arms)", "1/s",
        "nonnegative", default=0.0)
    chase_attitude_kp_1_s2: float | None = param(
        "reactionless chase: base attitude stiffness of the capture law's third task row, "
        "theta0_dd_cmd = -kd (theta0_dot) - kp (theta0 - theta0_ref) (control.capture; given with "
        "chase_attitude_kd_1_s; default none: the redundancy damps the self-motion)", "1/s^2",
        "nonnegative", default=None)
    chase_attitude_kd_1_s: float | None = param(
        "reactionless chase: base attitude rate damping of the capture law's third task row "
        "(given with chase_attitude_kp_1_s2; default none)", "1/s", "nonnegative", default=None)
    stabilization_kp_1_s2: tuple[float, ...] = param(
        "stabilisation: joint hold stiffness per joint", "1/s^2", "positive", min_len=1)
    stabilization_kd_1_s: tuple[float, ...] = param(
        "stabilisation: joint hold damping per joint", "1/s", "positive", min_len=1)
    vibration_damping_Nms_rad: tuple[float, ...] | None = param(
        "stabilisation: damping torque per unit flexible part of the joint rate, per joint "
        "(keep below 2 M_red / dt, see flexcapture_env.control.capture; default none)",
        "N m s/rad", "nonnegative", default=None)
    pd_kp_Nm_rad: tuple[float, ...] | None = param(
        "PD baseline stiffness per joint (default: K_p times the diagonal of the rigid-arm "
        "joint inertia at the initial configuration)", "N m/rad", "positive", default=None)
    pd_kd_Nms_rad: tuple[float, ...] | None = param(
        "PD baseline damping per joint (default: K_d times the diagonal of the rigid-arm "
        "joint inertia at the initial configuration)", "N m s/rad", "positive", default=None)
    model_error: ModelErrorConfig = param(
        "model error of the controller's internal model", default_factory=ModelErrorConfig)

    def _check(self) -> None:
        if (self.pd_kp_Nm_rad is None) != (self.pd_kd_Nms_rad is None):
            missing = "pd_kd_Nms_rad" if self.pd_kd_Nms_rad is None else "pd_kp_Nm_rad"
            raise ConfigError(": missing; pd_kp_Nm_rad and pd_kd_Nms_rad are given together",
                              missing)
        if (self.chase_attitude_kp_1_s2 is None) != (self.chase_attitude_kd_1_s is None):
            missing = ("chase_attitude_kd_1_s" if self.chase_attitude_kd_1_s is None
                       else "chase_attitude_kp_1_s2")
            raise ConfigError(": missing; chase_attitude_kp_1_s2 and chase_attitude_kd_1_s are "
                              "given together", missing)
        lengths = {
            name: len(getattr(self, name))
            for name in CONTROL_PER_JOINT_FIELDS
            if getattr(self, name) is not None
        }
        expected = lengths["joint_kp_1_s2"]
        for name, length in lengths.items():
            if length != expected:
                raise ConfigError(
                    f" = {_show(getattr(self, name))}: expected {expected} values (one per "
                    f"joint, as joint_kp_1_s2), got {length}",
                    name,
                )

    @property
    def n_joints(self) -> int:
        """Number of joints the per-joint gains are given for."""
        return len(self.joint_kp_1_s2)


@dataclasses.dataclass(frozen=True)
class TargetConfig(Section):
    """The static target of the paper: a rigid free-floating body at rest in the orbit frame,
    grasped at a cylindrical handle (a pin of ``handle_radius_m`` normal to the plane)."""

    mass_kg: float = param("target mass", "kg", "positive")
    inertia_kgm2: float = param("target inertia about z through its centre of mass", "kg m^2", "positive")
    size_m: tuple[float, float] = param("target body width and height (drawing and the reach check)", "m",
                                        "positive")
    handle_position_m: tuple[float, float] = param(
        "initial handle position in the inertial frame (the capture point)", "m")
    handle_offset_m: tuple[float, float] = param(
        "handle position in the target frame, from the target's centre of mass", "m")
    handle_radius_m: float = param("handle (pin) radius", "m", "positive", default=0.01)
    angle_rad: float = param("initial target attitude", "rad", default=0.0)
    anchored: bool = param("hold the target fixed (infinite mass; tests)", default=False)


@dataclasses.dataclass(frozen=True)
class ContactConfig(Section):
    """Compliant gripper-handle contact: Hunt-Crossley normal force with regularised Coulomb
    friction (``flexcapture_env.model.contact``)."""

    stiffness_N_m_exp: float = param("Hunt-Crossley stiffness k of F_n = k d^n (1 + chi d_dot)",
                                     "N/m^n", "positive", default=2.0e5)
    exponent: float = param("Hunt-Crossley exponent n (1.5: Hertz)", "", "positive", default=1.5)
    damping_s_m: float = param("Hunt-Crossley damping factor chi", "s/m", "nonnegative", default=8.0)
    friction_coefficient: float = param("Coulomb friction coefficient mu", "", "nonnegative", default=0.3)
    friction_regularisation_m_s: float = param(
        "slip speed at which friction reaches tanh(1) of mu F_n", "m/s", "positive", default=1e-3)
    gripper_radius_m: float = param("radius of the gripper's contact surface at the hand point", "m",
                                    "positive", default=0.02)
    substep_s: float = param("longest physics substep while in or near contact: a physics step there is split "
                             "into ceil(dt / substep_s) equal substeps, the force held over each, so the contact "
                             "is resolved alike at every physics step dt", "s", "positive", default=5e-5)


@dataclasses.dataclass(frozen=True)
class CaptureConfig(Section):
    """When the grasp closes, and what counts as a failed capture."""

    envelope_m: float = param("the gripper's jaws reach the handle when the gripper surface is within this "
                              "gap of it (the capture envelope)", "m", "nonnegative", default=0.005)
    closing_time_s: float = param("the jaws close when the handle has stayed in the envelope this long ...",
                                  "s", "nonnegative", default=0.05)
    max_relative_speed_m_s: float = param("... and the hand-handle relative speed is then below this", "m/s",
                                          "positive", default=0.01)
    max_contact_force_N: float = param("a contact force above this fails the capture", "N", "positive",
                                       default=200.0)
    solid_target_body: bool = param("before the grasp the gripper touching the target's body (``target.size_m``), "
                                    "or the last link crossing it, fails the capture (``collision``); false: only "
                                    "the handle is there", default=True)
    escape_margin_m: float = param("the target has escaped when its handle is this far beyond the arm's "
                                   "reach from joint 1", "m", "positive", default=0.2)


@dataclasses.dataclass(frozen=True)
class MissionConfig(Section):
    """The baseline capture mission (``flexcapture_env.mission``): phases and their switches."""

    control_period_s: float = param("controller sample period (zero-order hold)", "s", "positive", default=0.01)
    approach_speed_m_s: float = param("mean hand speed of the planned approach (sets its duration)", "m/s",
                                      "positive", default=0.05)
    plan_mode: str = param("planner: reactionless (redundant arms) or generalized_jacobian",
                           choices=("reactionless", "generalized_jacobian"), default="reactionless")
    contact_overlap_m: float = param("the planned hand path ends this far into the handle, so the hand "
                                     "touches it still moving (an impact)", "m", "nonnegative", default=0.02)
    capture_switch_gap_m: float = param("switch from tracking to the capture controller at this gap",
                                        "m", "nonnegative", default=0.02)
    capture_controller: str = param("controller around contact: impedance (eq. 17-18) or computed_torque",
                                    choices=("impedance", "computed_torque"), default="impedance")
    capture_timeout_s: float = param("no grasp this long after the planned arrival (a matched handle's: the end "
                                     "of the relative approach) fails the mission",
                                     "s", "positive", default=3.0)
    match_duration_s: float = param("a handle faster than the grasp closes at: the hand's co-rotating approach from "
                                    "the standoff to the handle lasts this long (``planning.handle_matching``; "
                                    "0 = never match)", "s", "nonnegative", default=2.0)
    match_max_turn_rad: float = param("... and at most as long as the target takes to turn this far (the arm "
                                      "cannot follow the hand round the target)", "rad", "positive", default=1.0)
    match_standoff_m: float = param("... the approach plan ends at rest this far out from the handle along its "
                                    "stem, outside the body's swept disc", "m", "positive", default=0.1)
    match_gap_m: float = param("... the co-rotating approach ends with the gripper this far from the handle "
                               "(inside the capture envelope, and within the 1 mm margin where the world "
                               "checks the grasp every physics step)", "m", "nonnegative", default=0.001)
    match_blend_s: float = param("... then the hand stops turning with the target over this long, moving on "
                                 "with the handle's centre", "s", "nonnegative", default=0.2)
    match_creep_m_s: float = param("... and closes on the handle at this speed relative to it (below the "
                                   "grasp's relative-speed limit)", "m/s", "positive", default=0.005)
    match_clearance_m: float = param("... every planned hand position keeps the gripper this far from the "
                                     "predicted target's body (else a later arrival is taken)", "m",
                                     "nonnegative", default=0.005)
    stabilise_duration_s: float = param("phase 5 length after the grasp", "s", "positive", default=2.0)
    stabilised_joint_rate_rad_s: float = param("success needs every joint slower than this at the end of "
                                               "phase 5", "rad/s", "positive", default=0.05)


@dataclasses.dataclass(frozen=True)
class WheelConfig(Section):
    """The base's reaction wheel about z (``sim.capture``: the physics; ``control.attitude``: the
    wheel attitude law). Optional: no ``wheels:`` section, no wheel (every result as without it)."""

    torque_limit_Nm: float = param("the wheel motor's largest torque on the rotor (the base gets the opposite)",
                                   "N m", "positive")
    momentum_limit_Nms: float = param("the rotor's largest angular momentum about z (its top speed times its "
                                      "axial inertia): a saturated wheel can only unload", "N m s", "positive")
    attitude_kp_1_s2: float = param("the wheel law's attitude gain per unit base inertia: the base torque "
                                    "wanted is u = -I (kp theta_err + kd rate)", "1/s^2", "nonnegative",
                                    default=0.04)
    attitude_kd_1_s: float = param("... and its rate gain per unit base inertia", "1/s", "nonnegative",
                                   default=0.4)


@dataclasses.dataclass(frozen=True, kw_only=True)
class Config(Section):
    """A complete FlexCapture configuration (the top level of a YAML file).

    ``source`` (file path or ``"<dict>"``) is bookkeeping: it is not a key of the file and is
    ignored when comparing configurations.
    """

    name: str = param("configuration name", constraint="nonempty")
    description: str = param("free-text description", default="")
    robot: RobotConfig = param("the robot")
    simulation: SimulationConfig = param("time integration", default_factory=SimulationConfig)
    control: ControlConfig | None = param("controller gains (optional)", default=None)
    target: TargetConfig | None = param("the target to capture (optional)", default=None)
    contact: ContactConfig = param("gripper-handle contact", default_factory=ContactConfig)
    capture: CaptureConfig = param("grasp condition and failure limits", default_factory=CaptureConfig)
    mission: MissionConfig = param("the baseline capture mission", default_factory=MissionConfig)
    wheels: WheelConfig | None = param("the base's reaction wheel about z (optional; none: no wheel)",
                                       default=None)
    source: str = param("where the configuration was read from", default=DICT_SOURCE,
                        internal=True, compare=False)


# --------------------------------------------------------------------------------------------
# The spatial model's schema (``model: spatial``; issue 23)
# --------------------------------------------------------------------------------------------
#: The models a configuration can describe (its top-level ``model:`` key) and the default.
#: ``planar`` reads into :class:`Config`, ``spatial`` into :class:`SpatialConfig`.
MODEL_KEY = "model"
PLANAR_MODEL = "planar"
SPATIAL_MODEL = "spatial"
MODELS = (PLANAR_MODEL, SPATIAL_MODEL)

#: A joint axis must have unit length to this (absolute) tolerance; it is stored as given (the
#: spatial chain normalises it). Values computed in double precision are within a few 1e-16; a
#: typed 0.7071 for cos 45 deg is 7e-6 off and is rejected (the error gives the normalised axis).
#: Equal to ``spatial.chain.AXIS_NORM_TOLERANCE`` (tests/test_spatial_config.py holds them equal).
AXIS_NORM_TOLERANCE = 1e-10
#: An inertia tensor's asymmetry, its negative principal moments and its violation of the
#: triangle inequality are allowed to this fraction of its largest entry (the round-off of a tensor
#: built as C diag C^T, ~1e-16). Equal to ``spatial.chain.INERTIA_RELATIVE_TOLERANCE``.
INERTIA_RELATIVE_TOLERANCE = 1e-12
#: Poisson's ratio of an isotropic elastic material lies in (-1, 1/2] (positive definite strain
#: energy: bulk and shear moduli > 0; 1/2 is incompressible).
POISSONS_RATIO_MIN = -1.0
POISSONS_RATIO_MAX = 0.5

#: The two ways of giving an inertia tensor (:class:`_InertiaInput`).
INERTIA_TENSOR_KEY = "inertia_kgm2"
MOMENTS_KEY = "moments_of_inertia_kgm2"
PRODUCTS_KEY = "products_of_inertia_kgm2"

Vector3 = tuple[float, float, float]
Matrix3 = tuple[Vector3, Vector3, Vector3]
ZERO_VECTOR3: Vector3 = (0.0, 0.0, 0.0)


def _show_matrix(matrix: Any) -> str:
    """A 3 x 3 matrix in YAML's nested-list form, six significant digits per entry."""
    rows = ", ".join("[" + ", ".join(f"{float(x):.6g}" for x in row) + "]" for row in matrix)
    return f"[{rows}]"


def inertia_tensor_problem(tensor: Any) -> str | None:
    """What makes ``tensor`` (3 x 3) no inertia tensor of a mass distribution, or ``None``.

    Checked (to :data:`INERTIA_RELATIVE_TOLERANCE` of its largest entry): symmetric, positive
    semi-definite (zero for a point mass), and its principal moments obey the triangle inequality
    I_1 <= I_2 + I_3 (I_2 + I_3 - I_1 = 2 int x_1^2 dm >= 0 in principal axes; about any point).
    The same checks as the spatial chain's (``spatial.chain._inertia``), without importing it.
    """
    matrix = np.asarray(tensor, dtype=float)
    tolerance = INERTIA_RELATIVE_TOLERANCE * float(np.max(np.abs(matrix)))
    asymmetry = float(np.max(np.abs(matrix - matrix.T)))
    if asymmetry > tolerance:
        return f"must be symmetric, |I - I^T| reaches {asymmetry:.3g} kg m^2"
    moments = np.linalg.eigvalsh(0.5 * (matrix + matrix.T))
    shown = ", ".join(f"{m:.6g}" for m in moments)
    if moments[0] < -tolerance:
        return f"must be positive semi-definite, its principal moments are [{shown}] kg m^2"
    if moments[2] > moments[0] + moments[1] + tolerance:
        return (f"violates the triangle inequality: principal moment {moments[2]:.6g} kg m^2 exceeds the sum "
                f"of the other two, {moments[0] + moments[1]:.6g} kg m^2 (principal moments [{shown}]): "
                "no mass distribution has it")
    return None


def _inertia_tensor_param(about: str) -> Any:
    """The field ``inertia_kgm2`` of a body's inertia about ``about`` (a point and axes)."""
    return param(f"inertia tensor about {about}, a 3 x 3 list of rows (or give {MOMENTS_KEY} and "
                 f"{PRODUCTS_KEY})", "kg m^2", default=None)


def _moments_param(about: str) -> Any:
    """The field ``moments_of_inertia_kgm2``: the diagonal of the tensor about ``about``."""
    return param(f"moments of inertia (I_xx, I_yy, I_zz) about {about} (instead of {INERTIA_TENSOR_KEY})",
                 "kg m^2", "nonnegative", default=None)


def _products_param() -> Any:
    """The field ``products_of_inertia_kgm2``: the tensor's off-diagonal entries."""
    return param("products of inertia (I_xy, I_xz, I_yz): the off-diagonal entries of the tensor, "
                 "I_xy = -int x y dm as in URDF and MuJoCo's fullinertia (default 0)", "kg m^2", default=None)


class _InertiaInput:
    """Mixin of the sections that hold a rigid body's inertia (base, rigid link, tip body).

    The inertia is given either as ``inertia_kgm2`` (the 3 x 3 tensor) or as
    ``moments_of_inertia_kgm2`` (I_xx, I_yy, I_zz) plus optional ``products_of_inertia_kgm2``
    (I_xy, I_xz, I_yz, the tensor's off-diagonal entries); each form is stored as given and
    :attr:`inertia_tensor_kgm2` is the tensor either way. Checked by :func:`inertia_tensor_problem`.
    """

    @property
    def inertia_tensor_kgm2(self) -> Matrix3:
        """The 3 x 3 inertia tensor (kg m^2), rows as tuples, from whichever form was given."""
        tensor = getattr(self, INERTIA_TENSOR_KEY)
        if tensor is not None:
            return tensor
        xx, yy, zz = getattr(self, MOMENTS_KEY)
        xy, xz, yz = getattr(self, PRODUCTS_KEY) or ZERO_VECTOR3
        return ((xx, xy, xz), (xy, yy, yz), (xz, yz, zz))

    def _check_inertia(self) -> None:
        tensor, moments, products = (getattr(self, key) for key in (INERTIA_TENSOR_KEY, MOMENTS_KEY, PRODUCTS_KEY))
        if tensor is not None and moments is not None:
            raise ConfigError(f": give either {INERTIA_TENSOR_KEY} or {MOMENTS_KEY} (with {PRODUCTS_KEY}), "
                              "not both", INERTIA_TENSOR_KEY)
        if tensor is not None and products is not None:
            raise ConfigError(f": goes with {MOMENTS_KEY}; with {INERTIA_TENSOR_KEY} the products are its "
                              "off-diagonal entries", PRODUCTS_KEY)
        if tensor is None and moments is None:
            spec = _spec(next(f for f in dataclasses.fields(self) if f.name == INERTIA_TENSOR_KEY))
            raise ConfigError(f": missing required key ({spec.doc}, {spec.unit})", INERTIA_TENSOR_KEY)
        problem = inertia_tensor_problem(self.inertia_tensor_kgm2)
        if problem is None:
            return
        if tensor is not None:
            raise ConfigError(f" = {_show_matrix(tensor)}: {problem}", INERTIA_TENSOR_KEY)
        with_products = f" with {PRODUCTS_KEY} = {_show(products)}" if products is not None else ""
        raise ConfigError(f" = {_show(moments)}{with_products}: the tensor {_show_matrix(self.inertia_tensor_kgm2)} "
                          f"{problem}", MOMENTS_KEY)


@dataclasses.dataclass(frozen=True, kw_only=True)
class SpatialBaseConfig(_InertiaInput, Section):
    """Rigid base (satellite) of the spatial free-floating robot: six degrees of freedom."""

    mass_kg: float = param("base mass", "kg", "positive")
    inertia_kgm2: Matrix3 | None = _inertia_tensor_param("the base centre of mass, in base axes")
    moments_of_inertia_kgm2: Vector3 | None = _moments_param("the base centre of mass, in base axes")
    products_of_inertia_kgm2: Vector3 | None = _products_param()
    size_m: tuple[float, float, float] = param(
        "base box edge lengths x, y, z (rendering and documentation)", "m", "positive")
    joint1_mount_m: Vector3 = param(
        "joint-1 position in the base frame relative to the base centre of mass", "m")

    def _check(self) -> None:
        self._check_inertia()


@dataclasses.dataclass(frozen=True)
class SpatialJointConfig(Section):
    """One revolute joint: where it sits in its parent's tip frame and the axis it turns about.

    At zero joint angles every frame has its parent's axes; the joint turns the child about
    ``axis`` (a unit vector in the parent's tip frame). Joint 1's parent is the base, and joint 1
    sits at ``robot.base.joint1_mount_m`` (its own ``offset_m`` stays zero).
    """

    axis: Vector3 = param("unit joint axis in the parent's tip frame (the base frame for joint 1)")
    offset_m: Vector3 = param("joint position in the parent link's tip frame, from the tip point (a flexible "
                              "link's undeformed tip node, a rigid link's tip_position_m)", "m",
                              default=ZERO_VECTOR3)
    joint_armature_kgm2: float = param(
        "reflected rotor inertia of the joint motor (rotor inertia x gear ratio^2), on the joint coordinate "
        "like MuJoCo's armature", "kg m^2", "nonnegative", default=0.0)

    def _check(self) -> None:
        norm = float(np.linalg.norm(self.axis))
        if norm == 0.0:
            raise ConfigError(f" = {_show(self.axis)}: the zero vector is no axis; give a unit vector", "axis")
        if abs(norm - 1.0) > AXIS_NORM_TOLERANCE:
            normalised = tuple(float(c) / norm for c in self.axis)
            raise ConfigError(f" = {_show(self.axis)}: must be a unit vector (norm 1 to {AXIS_NORM_TOLERANCE:g}), "
                              f"its norm is {norm!r}; normalised: {_show(normalised)}", "axis")


#: Input keys of each spatial cross-section shape (:class:`SpatialCrossSection`).
SPATIAL_CROSS_SECTION_INPUTS: dict[str, tuple[str, ...]] = {
    "solid_circle": ("diameter_m",),
    "tube": ("outer_diameter_m", "wall_thickness_m"),
    "rectangle": ("width_y_m", "height_z_m"),
    "custom": ("area_m2", "I_y_m4", "I_z_m4", "torsion_constant_m4"),
}


@dataclasses.dataclass(frozen=True)
class SpatialCrossSection(Section):
    """Cross-section of a spatial beam, in its principal axes: y (bending in the x-y plane, the
    planar model's) and z (bending in the x-z plane, out of the plane).

    ``shape`` selects the inputs: ``solid_circle`` -> ``diameter_m``; ``tube`` ->
    ``outer_diameter_m`` and ``wall_thickness_m`` (the planar :class:`CrossSection`'s shapes and
    keys); ``rectangle`` -> ``width_y_m`` (along y) and ``height_z_m`` (along z), so EI_y != EI_z;
    ``custom`` -> ``area_m2``, ``I_y_m4`` (int z^2 dA), ``I_z_m4`` (int y^2 dA) and
    ``torsion_constant_m4`` (St-Venant J). :attr:`geometry` is the ``sections.SectionGeometry``
    (A, I_y, I_z, J: circles J = I_p, the rectangle's J from Saint-Venant's series).
    """

    shape: str = param("cross-section shape", choices=tuple(SPATIAL_CROSS_SECTION_INPUTS))
    diameter_m: float | None = param("solid circle diameter", "m", "positive", default=None)
    outer_diameter_m: float | None = param("tube outer diameter", "m", "positive", default=None)
    wall_thickness_m: float | None = param("tube wall thickness", "m", "positive", default=None)
    width_y_m: float | None = param("rectangle side along y (in the plane of the links' x-y bending)", "m",
                                    "positive", default=None)
    height_z_m: float | None = param("rectangle side along z", "m", "positive", default=None)
    area_m2: float | None = param("custom: cross-section area A", "m^2", "positive", default=None)
    I_y_m4: float | None = param("custom: second moment int z^2 dA (bending in the x-z plane)", "m^4",
                                 "positive", default=None)
    I_z_m4: float | None = param("custom: second moment int y^2 dA (bending in the x-y plane)", "m^4",
                                 "positive", default=None)
    torsion_constant_m4: float | None = param("custom: St-Venant torsion constant J (<= I_y + I_z)", "m^4",
                                              "positive", default=None)
    geometry: Any = param("derived: the sections.SectionGeometry", default=None, internal=True,
                          compare=False)

    @classmethod
    def valid_keys(cls, data: Mapping[str, Any]) -> tuple[str, ...]:
        """``shape`` plus the inputs of the given shape (all keys if the shape is unknown)."""
        shape = data.get("shape")
        if isinstance(shape, str) and shape in SPATIAL_CROSS_SECTION_INPUTS:
            return ("shape", *SPATIAL_CROSS_SECTION_INPUTS[shape])
        return super().valid_keys(data)

    def _check(self) -> None:
        inputs = SPATIAL_CROSS_SECTION_INPUTS[self.shape]
        for name in inputs:
            if getattr(self, name) is None:
                raise ConfigError(f": missing required key for shape {self.shape!r}", name)
        for name in self.valid_keys({}):
            if name not in ("shape", *inputs) and getattr(self, name) is not None:
                raise ConfigError(f" = {_show(getattr(self, name))}: not used by shape {self.shape!r} "
                                  f"(its inputs: {', '.join(inputs)})", name)
        if self.shape == "tube" and self.wall_thickness_m >= self.outer_diameter_m / 2.0:
            raise ConfigError(f" = {self.wall_thickness_m!r}: must be < outer_diameter_m / 2 = "
                              f"{self.outer_diameter_m / 2.0!r} (m)", "wall_thickness_m")
        if self.shape in ("solid_circle", "tube"):  # the planar section's area and I (beam3d.section_from_config)
            inputs = {key: getattr(self, key) for key in CROSS_SECTION_INPUTS[self.shape]}
            circle = CrossSection(shape=self.shape, **inputs)
            geometry = sections.circular_section(circle.area_m2, circle.second_moment_m4)
        elif self.shape == "rectangle":
            geometry = sections.rectangular_section(self.width_y_m, self.height_z_m)
        else:
            try:
                geometry = sections.SectionGeometry(self.area_m2, self.I_y_m4, self.I_z_m4, self.torsion_constant_m4)
            except ValueError as err:
                raise ConfigError(f" = {self.torsion_constant_m4!r}: {err}", "torsion_constant_m4") from None
        object.__setattr__(self, "geometry", geometry)


@dataclasses.dataclass(frozen=True)
class FlexibleLinkConfig(Section):
    """A flexible link: a spatial Euler-Bernoulli beam (``spatial.beam3d``) along its frame's x axis
    from the joint, bending in both planes, twisting (St-Venant) and stretching."""

    length_m: float = param("beam length (joint to tip node)", "m", "positive")
    mass_per_length_kg_m: float = param("distributed beam mass per length", "kg/m", "positive")
    youngs_modulus_Pa: float = param("Young's modulus of the beam material", "Pa", "positive")
    cross_section: SpatialCrossSection = param("beam cross-section")
    shear_modulus_Pa: float | None = param("shear modulus G (or give poissons_ratio)", "Pa", "positive",
                                           default=None)
    poissons_ratio: float | None = param("Poisson's ratio nu, G = E / (2 (1 + nu)) (or give shear_modulus_Pa)",
                                         default=None)
    n_elements: int = param("number of beam finite elements", "", "positive", default=1)
    geometric_stiffening: bool = param("include the geometric (centrifugal) stiffening of the beam",
                                       default=True)

    def _check(self) -> None:
        if (self.shear_modulus_Pa is None) == (self.poissons_ratio is None):
            given = "both" if self.shear_modulus_Pa is not None else "neither"
            raise ConfigError(f": give exactly one of shear_modulus_Pa and poissons_ratio, got {given}",
                              "shear_modulus_Pa")
        nu = self.poissons_ratio
        if nu is not None and not POISSONS_RATIO_MIN < nu <= POISSONS_RATIO_MAX:
            raise ConfigError(f" = {nu!r}: must be in ({POISSONS_RATIO_MIN:g}, {POISSONS_RATIO_MAX:g}] "
                              "(an isotropic material)", "poissons_ratio")

    @property
    def G_Pa(self) -> float:  # noqa: N802 - engineering symbol
        """Shear modulus G (Pa): as given, or E / (2 (1 + nu)) (``sections.shear_modulus``)."""
        if self.shear_modulus_Pa is not None:
            return self.shear_modulus_Pa
        return sections.shear_modulus(self.youngs_modulus_Pa, self.poissons_ratio)

    @property
    def EA_N(self) -> float:  # noqa: N802 - engineering symbol
        """Axial stiffness E A (N)."""
        return self.youngs_modulus_Pa * self.cross_section.geometry.area_m2

    @property
    def EI_y_Nm2(self) -> float:  # noqa: N802 - engineering symbol
        """Bending stiffness E I_y in the x-z plane (out of the plane) (N m^2)."""
        return self.youngs_modulus_Pa * self.cross_section.geometry.I_y_m4

    @property
    def EI_z_Nm2(self) -> float:  # noqa: N802 - engineering symbol
        """Bending stiffness E I_z in the x-y plane, the planar model's EI (N m^2)."""
        return self.youngs_modulus_Pa * self.cross_section.geometry.I_z_m4

    @property
    def GJ_Nm2(self) -> float:  # noqa: N802 - engineering symbol
        """St-Venant torsional stiffness G J (N m^2)."""
        return self.G_Pa * self.cross_section.geometry.torsion_constant_m4

    @property
    def polar_mass_moment_kgm(self) -> float:
        """rho I_p = (rho A) (I_y + I_z) / A, the sections' polar mass moment per length (kg m^2/m)."""
        geometry = self.cross_section.geometry
        return self.mass_per_length_kg_m * geometry.polar_moment_m4 / geometry.area_m2

    @property
    def beam_mass_kg(self) -> float:
        """Distributed mass of the beam, mass_per_length * length (kg)."""
        return self.mass_per_length_kg_m * self.length_m


@dataclasses.dataclass(frozen=True, kw_only=True)
class RigidLinkConfig(_InertiaInput, Section):
    """A rigid link: a body in the link frame (origin at its joint, the parent's axes at zero angle)."""

    mass_kg: float = param("link body mass", "kg", "nonnegative")
    com_m: Vector3 = param("link body centre of mass in the link frame, from the joint", "m")
    inertia_kgm2: Matrix3 | None = _inertia_tensor_param("the link's centre of mass, in link axes")
    moments_of_inertia_kgm2: Vector3 | None = _moments_param("the link's centre of mass, in link axes")
    products_of_inertia_kgm2: Vector3 | None = _products_param()
    tip_position_m: Vector3 = param("the link's tip point in the link frame, from the joint: the tip body sits "
                                    "there and the next joint's offset_m is measured from it", "m",
                                    default=ZERO_VECTOR3)

    def _check(self) -> None:
        self._check_inertia()


@dataclasses.dataclass(frozen=True, kw_only=True)
class TipBodyConfig(_InertiaInput, Section):
    """A rigid body at a link's tip point (the next joint's actuator, a gripper): ``beam3d.TipBody``."""

    mass_kg: float = param("tip body mass (at the tip point)", "kg", "nonnegative")
    inertia_kgm2: Matrix3 | None = _inertia_tensor_param("the tip point (a flexible link's tip node), in link axes")
    moments_of_inertia_kgm2: Vector3 | None = _moments_param("the tip point, in link axes")
    products_of_inertia_kgm2: Vector3 | None = _products_param()

    def _check(self) -> None:
        self._check_inertia()


@dataclasses.dataclass(frozen=True, kw_only=True)
class SpatialLinkConfig(Section):
    """One link of the spatial chain: ``rigid`` or ``flexible`` (exactly one), and its tip body."""

    rigid: RigidLinkConfig | None = param("a rigid link (or give flexible)", default=None)
    flexible: FlexibleLinkConfig | None = param("a flexible link (or give rigid)", default=None)
    tip: TipBodyConfig = param("the body at the link's tip (zero mass and inertia for none)")

    def _check(self) -> None:
        if (self.rigid is None) == (self.flexible is None):
            given = "both" if self.rigid is not None else "neither"
            raise ConfigError(f": give exactly one of rigid and flexible, got {given}")

    @property
    def is_flexible(self) -> bool:
        """A flexible link (else rigid)."""
        return self.flexible is not None

    @property
    def tip_position_m(self) -> Vector3:
        """The tip point in the link frame (m): a flexible link's undeformed tip node (L, 0, 0), a rigid
        link's ``tip_position_m``."""
        if self.flexible is not None:
            return (self.flexible.length_m, 0.0, 0.0)
        return self.rigid.tip_position_m

    @property
    def mass_kg(self) -> float:
        """Link body (or beam) and tip body (kg)."""
        body = self.flexible.beam_mass_kg if self.flexible is not None else self.rigid.mass_kg
        return body + self.tip.mass_kg


@dataclasses.dataclass(frozen=True, kw_only=True)
class SpatialRobotConfig(Section):
    """Spatial free-floating robot: a six-DOF rigid base and a serial chain of revolute joints with
    any axes and offsets, each turning a rigid or flexible link (``joints[i]`` turns ``links[i]``)."""

    base: SpatialBaseConfig = param("rigid base")
    joints: tuple[SpatialJointConfig, ...] = param("revolute joints, from the base outwards", min_len=1)
    links: tuple[SpatialLinkConfig, ...] = param("links, one per joint, from the base outwards", min_len=1)
    stiffness_damping_s: float = param(
        "stiffness-proportional structural damping coefficient beta of the flexible links, D = beta K", "s",
        "nonnegative", default=0.0)
    initial_joint_angles_rad: tuple[float, ...] = param(
        "initial joint angles, one per joint (default all zero)", "rad", default=())
    end_effector_offset_m: Vector3 = param("the end-effector point in the last link's tip frame, from its tip "
                                           "point", "m", default=ZERO_VECTOR3)

    @property
    def n_joints(self) -> int:
        """Number of joints (= number of links)."""
        return len(self.joints)

    @property
    def n_flexible_links(self) -> int:
        """Number of flexible links."""
        return sum(link.is_flexible for link in self.links)

    @property
    def total_mass_kg(self) -> float:
        """Base, link bodies, beams and tip bodies (kg)."""
        return self.base.mass_kg + sum(link.mass_kg for link in self.links)

    def _check(self) -> None:
        if len(self.links) != self.n_joints:
            raise ConfigError(f": {len(self.links)} links for {self.n_joints} joints; give one link per joint",
                              "links")
        first = self.joints[0].offset_m
        if any(c != 0.0 for c in first):
            raise ConfigError(f" = {_show(first)}: joint 1 sits at base.joint1_mount_m; leave its offset_m "
                              "zero (or omit it)", "joints[0].offset_m")
        angles = self.initial_joint_angles_rad
        if not angles:
            object.__setattr__(self, "initial_joint_angles_rad", (0.0,) * self.n_joints)
        elif len(angles) != self.n_joints:
            raise ConfigError(f" = {_show(angles)}: expected {self.n_joints} values (one per joint), "
                              f"got {len(angles)}", "initial_joint_angles_rad")


@dataclasses.dataclass(frozen=True, kw_only=True)
class SpatialConfig(Section):
    """A complete configuration of the spatial (3D) model: the top level of a YAML file with
    ``model: spatial``. The planar model's control, target, capture and mission sections come with
    the 3D capture task; ``simulation`` and ``contact`` (the same Hunt-Crossley law's parameters)
    carry over.

    ``source`` (file path or ``"<dict>"``) is bookkeeping, as in :class:`Config`.
    """

    name: str = param("configuration name", constraint="nonempty")
    description: str = param("free-text description", default="")
    model: str = param("the model this file describes", choices=(SPATIAL_MODEL,), default=SPATIAL_MODEL)
    robot: SpatialRobotConfig = param("the robot")
    simulation: SimulationConfig = param("time integration", default_factory=SimulationConfig)
    contact: ContactConfig | None = param("gripper-handle contact (optional)", default=None)
    source: str = param("where the configuration was read from", default=DICT_SOURCE,
                        internal=True, compare=False)


#: The configuration class of each model.
MODEL_CONFIGS: dict[str, type] = {PLANAR_MODEL: Config, SPATIAL_MODEL: SpatialConfig}

#: Keys of the planar schema that the spatial one places elsewhere, with where (error hints).
PLANAR_KEYS_IN_SPATIAL: dict[str, str] = {
    "geometric_stiffening": "per flexible link: robot.links[i].flexible.geometric_stiffening",
    "length_m": "under robot.links[i].flexible (a rigid link has tip_position_m)",
    "mass_per_length_kg_m": "under robot.links[i].flexible",
    "youngs_modulus_Pa": "under robot.links[i].flexible",
    "cross_section": "under robot.links[i].flexible",
    "n_elements": "under robot.links[i].flexible",
    "tip_mass_kg": "robot.links[i].tip.mass_kg",
    "tip_inertia_kgm2": "robot.links[i].tip.inertia_kgm2 (a 3 x 3 tensor)",
    "joint_armature_kgm2": "robot.joints[i].joint_armature_kgm2",
}



# --------------------------------------------------------------------------------------------
# YAML reading
# --------------------------------------------------------------------------------------------
class _YamlLoader(yaml.SafeLoader):
    """Safe loader that reads ``1e-3`` as a float (YAML 1.1 would give a string) and rejects
    duplicate keys."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _read_yaml(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise ConfigError(f"cannot read config file: {reason}", source=str(path)) from exc
    try:
        return yaml.load(text, Loader=_YamlLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise ConfigError(f"YAML syntax error: {exc}", source=str(path)) from exc


# --------------------------------------------------------------------------------------------
# Finding configs
# --------------------------------------------------------------------------------------------
def _config_dir() -> Any:
    """Directory (a Traversable) of the shipped YAML configs.

    The installed package ``flexcapture_env.configs``; in a source checkout, where that package
    is not importable, the repository's ``configs/`` directory next to the package.
    """
    try:
        return importlib.resources.files(CONFIG_PACKAGE)
    except ModuleNotFoundError:
        return SOURCE_TREE_CONFIG_DIR


def available_configs(model: str | None = None) -> tuple[str, ...]:
    """Names of the shipped configurations (for ``load_config(name)``), sorted.

    :param model: ``None`` (default): every shipped configuration, planar and spatial; ``"planar"``
        or ``"spatial"``: those whose top-level ``model:`` key (default planar) names that model.
    """
    if model is not None and model not in MODELS:
        raise ConfigError(f"unknown model {model!r}; valid models: {', '.join(MODELS)}{did_you_mean(model, MODELS)}")
    directory = _config_dir()
    names = {
        entry.name.rsplit(".", 1)[0]
        for entry in directory.iterdir()
        if entry.is_file() and entry.name.endswith(YAML_SUFFIXES)
    }
    if model is not None:
        names = {name for name in names if _model_of(_read_yaml(_resolve_name(name))) == model}
    return tuple(sorted(names))


def _model_of(data: Any) -> Any:
    """The ``model:`` key of plain config data (``"planar"`` when absent or not a mapping)."""
    return data.get(MODEL_KEY, PLANAR_MODEL) if isinstance(data, Mapping) else PLANAR_MODEL


def _is_path(spec: str | os.PathLike[str]) -> bool:
    if isinstance(spec, os.PathLike):
        return True
    separators = {"/", os.sep} | ({os.altsep} if os.altsep else set())
    return spec.endswith(YAML_SUFFIXES) or any(s in spec for s in separators)


def _resolve_name(name: str) -> Path:
    directory = _config_dir()
    for suffix in YAML_SUFFIXES:
        resource = directory / f"{name}{suffix}"
        if resource.is_file():
            return Path(str(resource))
    available = ", ".join(available_configs()) or "(none found)"
    raise ConfigError(
        f"unknown config name {name!r}; available: {available} (or pass a path to a .yaml file)"
    )


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------
def _merge(base: Any, override: Any, path: str = "") -> Any:
    """Deep-merge ``override`` into ``base`` (both plain data; neither is modified).

    Mappings merge key by key; a mapping with integer keys merges into a list element-wise
    (``{"links": {0: {"tip_mass_kg": 2.0}}}``); anything else replaces the base value.
    """
    if isinstance(override, Mapping) and isinstance(base, Mapping):
        merged = dict(base)
        for key, value in override.items():
            child = f"{path}.{key}" if path else str(key)
            merged[key] = _merge(base[key], value, child) if key in base else copy.deepcopy(value)
        return merged
    if isinstance(override, Mapping) and isinstance(base, list) and all(
        isinstance(k, int) and not _is_bool(k) for k in override
    ):
        merged_list = list(base)
        for index, value in override.items():
            if not -len(base) <= index < len(base):
                raise ConfigError(
                    f": override index {index} out of range (list has {len(base)} items)", path
                )
            merged_list[index] = _merge(base[index], value, f"{path}[{index}]")
        return merged_list
    return copy.deepcopy(override)


def _plain(data: Any) -> Any:
    """Turn nested mappings/tuples (and Section instances) into plain dicts/lists."""
    if isinstance(data, Section):
        return data.to_dict()
    if isinstance(data, Mapping):
        return {k: _plain(v) for k, v in data.items()}
    if isinstance(data, tuple):
        return [_plain(v) for v in data]
    return data


def _load_raw(spec: str | os.PathLike[str] | Mapping[str, Any] | Config | SpatialConfig) -> tuple[Any, str]:
    """Read a config spec into plain data; return ``(data, source)``."""
    if isinstance(spec, (Config, SpatialConfig)):
        return spec.to_dict(), spec.source
    if isinstance(spec, Mapping):
        return _plain(spec), DICT_SOURCE
    if not isinstance(spec, (str, os.PathLike)):
        raise ConfigError(
            f"expected a config name, a path or a dict, got {type(spec).__name__}"
        )
    path = Path(spec) if _is_path(spec) else _resolve_name(str(spec))
    if not path.is_file():
        raise ConfigError("config file not found", source=str(path))
    return _read_yaml(path), str(path)


def _check_model_keys(data: Mapping[str, Any], model: str) -> None:
    """Name a key that only the *other* model's schema has (a planar key in a spatial config, a spatial
    key in a planar one) at the top level, in ``robot`` or in a ``robot.links`` entry, and say where it
    belongs. Keys of neither schema are left to the schema's own "unknown key" error."""
    spatial = model == SPATIAL_MODEL
    planar_levels = (Config, RobotConfig, LinkConfig)
    spatial_levels = (SpatialConfig, SpatialRobotConfig, SpatialLinkConfig)
    own, other = (spatial_levels, planar_levels) if spatial else (planar_levels, spatial_levels)
    robot = data.get("robot")
    links = robot.get("links") if isinstance(robot, Mapping) else None
    levels: list[tuple[str, Any, int]] = [("", data, 0), ("robot", robot, 1)]
    if isinstance(links, (list, tuple)):
        levels += [(f"robot.links[{index}]", link, 2) for index, link in enumerate(links)]
    for path, node, level in levels:
        if not isinstance(node, Mapping):
            continue
        own_keys = tuple(f.name for f in _schema_fields(own[level]))
        other_keys = {f.name for f in _schema_fields(other[level])} - {MODEL_KEY}
        for key in node:
            if key in own_keys or key not in other_keys:
                continue
            if spatial:
                where = PLANAR_KEYS_IN_SPATIAL.get(key)
                hint = (f"in the spatial model: {where}" if where
                        else f"the spatial model's keys here: {', '.join(own_keys)}")
                detail = f": a key of the planar model only ({MODEL_KEY}: {PLANAR_MODEL}); {hint}"
            else:
                detail = (f": a key of the spatial model; give {MODEL_KEY}: {SPATIAL_MODEL} at the top level "
                          f"(the default model is {PLANAR_MODEL})")
            raise ConfigError(detail, f"{path}.{key}" if path else str(key))


def load_config(
    spec: str | os.PathLike[str] | Mapping[str, Any] | Config | SpatialConfig,
    overrides: Mapping[str, Any] | None = None,
) -> Config | SpatialConfig:
    """Load and validate a configuration.

    :param spec: a shipped config name (``"paper_2link"``; see :func:`available_configs`), a
        path (a :class:`pathlib.Path`, or a string ending in ``.yaml``/``.yml`` or containing a
        path separator), a plain ``dict`` of the file's structure, or a :class:`Config` or
        :class:`SpatialConfig`.
    :param overrides: nested dict deep-merged into the data before validation, e.g.
        ``{"robot": {"stiffness_damping_s": 0.0}}``; ``{"robot": {"links": {0: {...}}}}``
        merges into one list element.
    :return: the validated, frozen configuration of the model the top-level ``model:`` key names:
        a :class:`Config` for ``planar`` (the default: a file without the key is planar), a
        :class:`SpatialConfig` for ``spatial``; ``cfg.source`` is the file path or ``"<dict>"``.
    :raises ConfigError: for any invalid input, naming the field's dotted path and the source.
    """
    data, source = _load_raw(spec)
    label = source
    if overrides:
        label = f"{source} (with overrides)"
        try:
            data = _merge(data, _plain(overrides))
        except ConfigError as err:
            raise err.from_source(label) from None
    if data is None:
        raise ConfigError("empty configuration", source=label)
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"expected a mapping at the top level, got {type(data).__name__}", source=label
        )
    model = _model_of(data)
    if not isinstance(model, str) or model not in MODELS:
        raise ConfigError(f" = {_show(model)}: unknown model; valid models: {', '.join(MODELS)}"
                          f"{did_you_mean(model, MODELS)}", MODEL_KEY, label)
    if model == PLANAR_MODEL:
        data = {key: value for key, value in data.items() if key != MODEL_KEY}
    try:
        _check_model_keys(data, model)
        config = _build_section(MODEL_CONFIGS[model], data)
    except ConfigError as err:
        raise err.from_source(label) from None
    return dataclasses.replace(config, source=source)
