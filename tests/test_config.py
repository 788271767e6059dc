"""Tests of the config system (flexcapture_env/config.py) and the shipped YAML configs."""

from __future__ import annotations

import copy
import dataclasses
import math
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from flexcapture_env.config import (
    BaseConfig,
    Config,
    ConfigError,
    ControlConfig,
    CrossSection,
    LinkConfig,
    ModelErrorConfig,
    RobotConfig,
    SimulationConfig,
    available_configs,
    load_config,
)

SHIPPED = ("paper_2link", "three_link")
REPO_CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"

# Hand-computed reference values (see the comments in the YAML files).
STEEL_DENSITY_KG_M3 = 7850.0
STEEL_E_PA = 210e9
PAPER_MASS_PER_LENGTH_KG_M = 1.5
ALU_DENSITY_KG_M3 = 2700.0
ALU_E_PA = 70e9
TUBE_OUTER_M = 0.030
TUBE_WALL_M = 0.0015
REL_TOL = 1e-12


def _yaml_path(name: str) -> Path:
    return REPO_CONFIG_DIR / f"{name}.yaml"


def _paper_dict() -> dict[str, Any]:
    return load_config("paper_2link").to_dict()


def _raises(data: dict[str, Any], *fragments: str) -> ConfigError:
    """Load ``data`` expecting a ConfigError whose message contains every fragment."""
    with pytest.raises(ConfigError) as info:
        load_config(data)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} not in {message!r}"
    return info.value


def _write(tmp_path: Path, text: str, name: str = "broken.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------
def test_available_configs_lists_shipped_files() -> None:
    assert set(SHIPPED) <= set(available_configs())


@pytest.mark.parametrize("name", SHIPPED)
def test_load_by_name_path_and_dict_agree(name: str) -> None:
    by_name = load_config(name)
    by_str_path = load_config(str(_yaml_path(name)))
    by_path = load_config(_yaml_path(name))
    by_dict = load_config(by_name.to_dict())
    assert by_name == by_str_path == by_path == by_dict
    assert by_name.name == name
    assert Path(by_name.source).name == f"{name}.yaml"
    assert by_dict.source == "<dict>"
    assert isinstance(by_name, Config)
    assert isinstance(by_name.robot, RobotConfig)
    assert isinstance(by_name.simulation, SimulationConfig)


@pytest.mark.parametrize("name", SHIPPED)
def test_to_dict_round_trip_is_plain_data(name: str) -> None:
    cfg = load_config(name)
    data = cfg.to_dict()
    assert load_config(data) == cfg
    assert load_config(data).to_dict() == data
    assert isinstance(data["robot"]["links"], list)
    assert isinstance(data["robot"]["base"]["size_m"], list)
    assert "source" not in data


@pytest.mark.parametrize("name", SHIPPED)
def test_load_from_copy_in_tmp_dir(name: str, tmp_path: Path) -> None:
    copied = tmp_path / f"{name}.yaml"
    shutil.copy(_yaml_path(name), copied)
    cfg = load_config(copied)
    assert cfg == load_config(name)
    assert cfg.source == str(copied)


def test_load_by_name_resolves_packaged_resource() -> None:
    cfg = load_config("paper_2link")
    source = Path(cfg.source)
    assert source.is_file()
    assert source.parent.name == "configs"


def test_config_dataclasses_are_frozen_and_replaceable() -> None:
    cfg = load_config("three_link")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.robot.base.mass_kg = 1.0  # type: ignore[misc]
    heavier = dataclasses.replace(cfg.robot.base, mass_kg=200.0)
    assert heavier.mass_kg == 200.0
    assert isinstance(heavier, BaseConfig)


def test_replace_revalidates() -> None:
    link = load_config("paper_2link").robot.links[0]
    with pytest.raises(ConfigError, match="tip_mass_kg = -2.0: must be >= 0"):
        dataclasses.replace(link, tip_mass_kg=-2.0)


def test_section_replace_is_dataclasses_replace_checking_the_changed_fields() -> None:
    """``Section.replace`` gives the section ``dataclasses.replace`` builds (equal, so equal hashes
    for the caches keyed on configs), re-runs the cross-field checks, and refuses a bad changed
    value with the same message."""
    cfg = load_config("three_link")
    link = cfg.robot.links[1]
    changes = {"youngs_modulus_Pa": link.youngs_modulus_Pa * 1.07, "tip_mass_kg": link.tip_mass_kg * 0.96}
    assert link.replace(**changes) == dataclasses.replace(link, **changes)
    target = cfg.target.replace(mass_kg=cfg.target.mass_kg * 1.03)
    assert cfg.replace(target=target) == dataclasses.replace(cfg, target=target)
    assert hash(cfg.replace(target=target)) == hash(dataclasses.replace(cfg, target=target))
    section = load_config("paper_2link").robot.links[0].cross_section
    bigger = section.replace(diameter_m=0.02)  # the derived area follows (the cross-field step)
    assert bigger.area_m2 == dataclasses.replace(section, diameter_m=0.02).area_m2 != section.area_m2
    for bad, message in (({"tip_mass_kg": -2.0}, "tip_mass_kg = -2.0: must be >= 0"),
                         ({"tip_mass_kg": float("nan")}, "tip_mass_kg = nan: must be finite")):
        with pytest.raises(ConfigError, match=message):
            link.replace(**bad)
    with pytest.raises(TypeError, match="unexpected field 'tip_mass'"):
        link.replace(tip_mass=1.0)


def test_replace_of_geometry_recomputes_derived_section() -> None:
    section = load_config("paper_2link").robot.links[0].cross_section
    diameter_m = 0.02
    bigger = dataclasses.replace(section, diameter_m=diameter_m)
    assert bigger.area_m2 == pytest.approx(math.pi * diameter_m**2 / 4.0, rel=REL_TOL)
    assert bigger.second_moment_m4 == pytest.approx(math.pi * diameter_m**4 / 64.0, rel=REL_TOL)


def test_overrides_are_deep_merged() -> None:
    cfg = load_config("three_link", overrides={"robot": {"geometric_stiffening": False}})
    reference = load_config("three_link")
    assert cfg.robot.geometric_stiffening is False
    assert cfg.robot.links == reference.robot.links
    assert cfg.robot.base == reference.robot.base
    assert cfg.source == reference.source


def test_overrides_into_one_list_element() -> None:
    cfg = load_config("three_link", overrides={"robot": {"links": {2: {"tip_mass_kg": 3.0}}}})
    assert cfg.robot.links[2].tip_mass_kg == 3.0
    assert cfg.robot.links[1] == load_config("three_link").robot.links[1]


def test_overrides_do_not_modify_inputs() -> None:
    data = _paper_dict()
    snapshot = copy.deepcopy(data)
    overrides = {"robot": {"base": {"mass_kg": 20.0}}}
    cfg = load_config(data, overrides=overrides)
    assert cfg.robot.base.mass_kg == 20.0
    assert data == snapshot


def test_invalid_override_names_field_and_source() -> None:
    with pytest.raises(ConfigError) as info:
        load_config("paper_2link", overrides={"robot": {"links": {0: {"tip_mass_kg": -1.0}}}})
    message = str(info.value)
    assert "paper_2link.yaml" in message
    assert "robot.links[0].tip_mass_kg = -1.0: must be >= 0 (kg)" in message


def test_defaults_applied() -> None:
    data = _paper_dict()
    del data["simulation"]
    del data["description"]
    robot = data["robot"]
    for key in ("geometric_stiffening", "stiffness_damping_s", "initial_joint_angles_rad"):
        del robot[key]
    for link in robot["links"]:
        del link["n_elements"]
    cfg = load_config(data)
    assert cfg.simulation == SimulationConfig()
    assert cfg.simulation.dt_s == 1e-3 and cfg.simulation.t_final_s == 5.0
    assert cfg.description == ""
    assert cfg.robot.geometric_stiffening is True
    assert cfg.robot.stiffness_damping_s == 0.0
    assert cfg.robot.initial_joint_angles_rad == (0.0, 0.0)
    assert all(link.n_elements == 1 for link in cfg.robot.links)


def test_ints_accepted_for_floats_and_numpy_for_tuples() -> None:
    data = _paper_dict()
    data["robot"]["base"]["mass_kg"] = 10
    data["robot"]["base"]["joint1_mount_m"] = np.array([0.5, 0.0])
    cfg = load_config(data)
    assert isinstance(cfg.robot.base.mass_kg, float)
    assert cfg.robot.base.joint1_mount_m == (0.5, 0.0)
    assert all(type(v) is float for v in cfg.robot.base.joint1_mount_m)


def test_yaml_exponent_without_dot_is_a_float(tmp_path: Path) -> None:
    text = _yaml_path("paper_2link").read_text(encoding="utf-8")
    text = text.replace("dt_s: 0.001", "dt_s: 1e-3")
    cfg = load_config(_write(tmp_path, text, "exp.yaml"))
    assert cfg.simulation.dt_s == 1e-3


def test_custom_cross_section() -> None:
    data = _paper_dict()
    area_m2, second_moment_m4 = 2.0e-4, 3.0e-9
    data["robot"]["links"][0]["cross_section"] = {
        "shape": "custom", "area_m2": area_m2, "second_moment_m4": second_moment_m4,
    }
    link = load_config(data).robot.links[0]
    assert link.cross_section.area_m2 == area_m2
    assert link.EI_Nm2 == pytest.approx(STEEL_E_PA * second_moment_m4, rel=REL_TOL)
    assert link.EA_N == pytest.approx(STEEL_E_PA * area_m2, rel=REL_TOL)


# --------------------------------------------------------------------------------------------
# The shipped configs' values
# --------------------------------------------------------------------------------------------
def test_paper_2link_table1_values() -> None:
    robot = load_config("paper_2link").robot
    assert robot.n_links == 2
    assert robot.base.mass_kg == 10.0
    assert robot.base.inertia_kgm2 == 0.015
    assert robot.base.size_m == (1.0, 1.0, 1.0)
    assert robot.base.joint1_mount_m == (0.5, 0.0)
    assert robot.geometric_stiffening is True
    assert robot.stiffness_damping_s == 0.0
    for link in robot.links:
        assert isinstance(link, LinkConfig)
        assert link.length_m == 0.2
        assert link.mass_per_length_kg_m == PAPER_MASS_PER_LENGTH_KG_M
        assert link.youngs_modulus_Pa == STEEL_E_PA
        assert link.tip_mass_kg == 1.0
        assert link.tip_inertia_kgm2 == 0.015
        assert link.n_elements == 1
        assert link.cross_section.shape == "solid_circle"


def test_paper_2link_rod_matches_steel_density() -> None:
    area_m2 = PAPER_MASS_PER_LENGTH_KG_M / STEEL_DENSITY_KG_M3
    diameter_m = math.sqrt(4.0 * area_m2 / math.pi)
    second_moment_m4 = math.pi * diameter_m**4 / 64.0
    link = load_config("paper_2link").robot.links[0]
    section = link.cross_section
    assert isinstance(section, CrossSection)
    assert section.diameter_m == pytest.approx(diameter_m, rel=REL_TOL)
    assert section.diameter_m == pytest.approx(0.0156, abs=1e-4)
    assert section.area_m2 == pytest.approx(area_m2, rel=REL_TOL)
    assert section.second_moment_m4 == pytest.approx(second_moment_m4, rel=REL_TOL)
    assert link.EA_N == pytest.approx(STEEL_E_PA * 1.5 / 7850.0, rel=REL_TOL)
    assert link.EA_N == pytest.approx(4.0127388535e7, rel=1e-9)
    assert link.EI_Nm2 == pytest.approx(610.1725068840, rel=1e-9)


def test_three_link_values() -> None:
    robot = load_config("three_link").robot
    inner_m = TUBE_OUTER_M - 2.0 * TUBE_WALL_M
    area_m2 = math.pi * (TUBE_OUTER_M**2 - inner_m**2) / 4.0
    second_moment_m4 = math.pi * (TUBE_OUTER_M**4 - inner_m**4) / 64.0
    assert robot.n_links == 3
    assert robot.base.mass_kg == 100.0
    assert robot.base.inertia_kgm2 == pytest.approx(100.0 * (1.0 + 1.0) / 12.0, rel=1e-12)
    assert [link.tip_mass_kg for link in robot.links] == [2.0, 1.5, 1.0]
    assert [link.tip_inertia_kgm2 for link in robot.links] == [0.004, 0.003, 0.002]
    assert robot.stiffness_damping_s == 0.002
    assert robot.initial_joint_angles_rad == (0.6, -1.2, 0.9)
    for link in robot.links:
        assert link.length_m == 1.0
        assert link.cross_section.shape == "tube"
        assert link.cross_section.inner_diameter_m == pytest.approx(0.027, rel=REL_TOL)
        assert link.cross_section.area_m2 == pytest.approx(area_m2, rel=REL_TOL)
        assert link.mass_per_length_kg_m == pytest.approx(ALU_DENSITY_KG_M3 * area_m2, rel=1e-12)
        assert link.mass_per_length_kg_m == pytest.approx(0.3626, abs=1e-4)
        assert link.EI_Nm2 == pytest.approx(ALU_E_PA * second_moment_m4, rel=REL_TOL)
        assert link.EA_N == pytest.approx(ALU_E_PA * area_m2, rel=REL_TOL)
        assert link.EI_Nm2 == pytest.approx(957.161305615, rel=1e-9)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_control_section(name: str) -> None:
    cfg = load_config(name)
    control = cfg.control
    assert isinstance(control, ControlConfig)
    assert control.n_joints == cfg.robot.n_links
    per_joint = ("joint_kp_1_s2", "joint_kd_1_s", "torque_limit_Nm", "stabilization_kp_1_s2",
                 "stabilization_kd_1_s", "vibration_damping_Nms_rad")
    for field in per_joint:
        assert len(getattr(control, field)) == cfg.robot.n_links, field
    # The shipped tracking loops are critically damped: K_d = 2 sqrt(K_p).
    for kp, kd in zip(control.joint_kp_1_s2, control.joint_kd_1_s):
        assert kd == pytest.approx(2.0 * math.sqrt(kp), rel=REL_TOL)
    for mass, damping, stiffness in zip(control.capture_inertia_kg, control.capture_damping_Ns_m,
                                        control.capture_stiffness_N_m):
        assert damping == pytest.approx(2.0 * math.sqrt(mass * stiffness), rel=REL_TOL)
    assert control.model_error == ModelErrorConfig(mass_scale=1.0, stiffness_scale=1.0)
    assert control.pd_kp_Nm_rad is None and control.pd_kd_Nms_rad is None


def test_control_section_of_another_robot_still_loads() -> None:
    """Dropping links keeps a loadable config; the controllers reject the gains when built."""
    data = load_config("three_link").to_dict()
    data["robot"]["links"] = data["robot"]["links"][:1]
    data["robot"]["initial_joint_angles_rad"] = [0.7]
    cfg = load_config(data)
    assert cfg.control.n_joints == 3 and cfg.robot.n_links == 1


def test_control_section_is_optional() -> None:
    data = _paper_dict()
    del data["control"]
    assert load_config(data).control is None


def test_control_defaults_applied() -> None:
    data = _paper_dict()
    for key in ("null_space_damping_1_s", "vibration_damping_Nms_rad", "model_error"):
        del data["control"][key]
    control = load_config(data).control
    assert control.null_space_damping_1_s == 0.0
    assert control.vibration_damping_Nms_rad is None
    assert control.model_error == ModelErrorConfig()
    assert (control.model_error.mass_scale, control.model_error.stiffness_scale) == (1.0, 1.0)


def test_replace_revalidates_control() -> None:
    control = load_config("paper_2link").control
    with pytest.raises(ConfigError, match=r"joint_kd_1_s\[1\] = -1.0: must be > 0 \(1/s\)"):
        dataclasses.replace(control, joint_kd_1_s=(20.0, -1.0))
    with pytest.raises(ConfigError, match="stiffness_scale = -0.2: must be > 0"):
        dataclasses.replace(control.model_error, stiffness_scale=-0.2)
    erroneous = dataclasses.replace(control, model_error=ModelErrorConfig(1.2, 0.8))
    assert erroneous.model_error.mass_scale == 1.2
    assert erroneous.model_error.stiffness_scale == 0.8


def test_model_error_override() -> None:
    cfg = load_config("three_link", overrides={"control": {"model_error": {"mass_scale": 1.2}}})
    assert cfg.control.model_error == ModelErrorConfig(mass_scale=1.2, stiffness_scale=1.0)
    assert cfg.control.joint_kp_1_s2 == load_config("three_link").control.joint_kp_1_s2


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_simulation_settings(name: str) -> None:
    assert load_config(name).simulation == SimulationConfig(dt_s=0.001, t_final_s=5.0)


# --------------------------------------------------------------------------------------------
# Errors: each names the dotted field path and the source
# --------------------------------------------------------------------------------------------
Mutation = Callable[[dict[str, Any]], None]


def _set(path: tuple[Any, ...], value: Any) -> Mutation:
    def mutate(data: dict[str, Any]) -> None:
        node = data
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = copy.deepcopy(value)  # a case's value is never shared with the next one
    return mutate


def _delete(path: tuple[Any, ...]) -> Mutation:
    def mutate(data: dict[str, Any]) -> None:
        node = data
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]
    return mutate


ERROR_CASES: list[tuple[str, Mutation, tuple[str, ...]]] = [
    ("unknown key", _set(("robot", "base", "masss_kg"), 10.0),
     ("robot.base.masss_kg: unknown key; valid keys: mass_kg, inertia_kgm2, size_m, "
      "joint1_mount_m",)),
    ("unknown top-level key", _set(("controller",), {}),
     ("controller: unknown key", "robot", "did you mean 'control'?")),
    ("missing key", _delete(("robot", "base", "mass_kg")),
     ("robot.base.mass_kg: missing required key",)),
    ("negative mass", _set(("robot", "links", 0, "tip_mass_kg"), -1.0),
     ("robot.links[0].tip_mass_kg = -1.0: must be >= 0 (kg)",)),
    ("negative base mass", _set(("robot", "base", "mass_kg"), -10.0),
     ("robot.base.mass_kg = -10.0: must be > 0 (kg)",)),
    ("zero length", _set(("robot", "links", 1, "length_m"), 0.0),
     ("robot.links[1].length_m = 0.0: must be > 0 (m)",)),
    ("string for number", _set(("robot", "base", "inertia_kgm2"), "0.015"),
     ("robot.base.inertia_kgm2 = '0.015': expected a number",)),
    ("bool for number", _set(("robot", "links", 0, "youngs_modulus_Pa"), True),
     ("robot.links[0].youngs_modulus_Pa = True: expected a number",)),
    ("bool for int", _set(("robot", "links", 0, "n_elements"), True),
     ("robot.links[0].n_elements = True: expected an integer",)),
    ("float for int", _set(("robot", "links", 0, "n_elements"), 2.5),
     ("robot.links[0].n_elements = 2.5: expected an integer",)),
    ("zero elements", _set(("robot", "links", 0, "n_elements"), 0),
     ("robot.links[0].n_elements = 0: must be > 0",)),
    ("int for bool", _set(("robot", "geometric_stiffening"), 1),
     ("robot.geometric_stiffening = 1: expected true or false",)),
    ("wrong tuple length", _set(("robot", "base", "size_m"), [1.0, 1.0]),
     ("robot.base.size_m = [1.0, 1.0]: expected 3 values, got 2",)),
    ("negative tuple element", _set(("robot", "base", "size_m"), [1.0, -1.0, 1.0]),
     ("robot.base.size_m[1] = -1.0: must be > 0 (m)",)),
    ("NaN", _set(("robot", "links", 1, "mass_per_length_kg_m"), float("nan")),
     ("robot.links[1].mass_per_length_kg_m = nan: must be finite",)),
    ("inf", _set(("simulation", "dt_s"), float("inf")), ("simulation.dt_s = inf: must be finite",)),
    ("NaN in tuple", _set(("robot", "base", "joint1_mount_m"), [float("nan"), 0.0]),
     ("robot.base.joint1_mount_m[0] = nan: must be finite",)),
    ("wrong number of joint angles", _set(("robot", "initial_joint_angles_rad"), [0.1, 0.2, 0.3]),
     ("robot.initial_joint_angles_rad", "expected 2 values"),),
    ("no links", _set(("robot", "links"), []), ("robot.links = []: expected at least 1",)),
    ("links not a list", _set(("robot", "links"), {"length_m": 1.0}),
     ("robot.links", "expected a list"),),
    ("section not a mapping", _set(("robot", "base"), 3.0),
     ("robot.base = 3.0: expected a mapping",)),
    ("negative damping", _set(("robot", "stiffness_damping_s"), -0.1),
     ("robot.stiffness_damping_s = -0.1: must be >= 0 (s)",)),
    ("unknown shape", _set(("robot", "links", 0, "cross_section", "shape"), "square"),
     ("robot.links[0].cross_section.shape = 'square': must be one of",)),
    ("input of another shape", _set(("robot", "links", 0, "cross_section", "area_m2"), 1e-4),
     ("robot.links[0].cross_section.area_m2: unknown key", "diameter_m"),),
    ("missing shape input",
     _set(("robot", "links", 0, "cross_section"), {"shape": "tube", "outer_diameter_m": 0.03}),
     ("robot.links[0].cross_section.wall_thickness_m: missing required key for shape 'tube'",)),
    ("tube wall too thick",
     _set(("robot", "links", 0, "cross_section"),
          {"shape": "tube", "outer_diameter_m": 0.03, "wall_thickness_m": 0.02}),
     ("robot.links[0].cross_section.wall_thickness_m = 0.02: must be < outer_diameter_m / 2",)),
    ("negative gain", _set(("control", "joint_kp_1_s2"), [100.0, -4.0]),
     ("control.joint_kp_1_s2[1] = -4.0: must be > 0 (1/s^2)",)),
    ("zero damping gain", _set(("control", "joint_kd_1_s"), [0.0, 20.0]),
     ("control.joint_kd_1_s[0] = 0.0: must be > 0 (1/s)",)),
    ("string gain", _set(("control", "stabilization_kp_1_s2"), ["100", 100.0]),
     ("control.stabilization_kp_1_s2[0] = '100': expected a number",)),
    ("gain list length", _set(("control", "torque_limit_Nm"), [1.0]),
     ("control.torque_limit_Nm = [1.0]: expected 2 values (one per joint, as joint_kp_1_s2), "
      "got 1",)),
    ("negative impedance stiffness", _set(("control", "capture_stiffness_N_m"), [25.0, -1.0]),
     ("control.capture_stiffness_N_m[1] = -1.0: must be >= 0 (N/m)",)),
    ("impedance axes", _set(("control", "capture_inertia_kg"), [1.0, 1.0, 1.0]),
     ("control.capture_inertia_kg = [1.0, 1.0, 1.0]: expected 2 values, got 3",)),
    ("negative vibration damping", _set(("control", "vibration_damping_Nms_rad"), [-0.1, 0.0]),
     ("control.vibration_damping_Nms_rad[0] = -0.1: must be >= 0 (N m s/rad)",)),
    ("zero mass scale", _set(("control", "model_error", "mass_scale"), 0.0),
     ("control.model_error.mass_scale = 0.0: must be > 0",)),
    ("unknown model-error key", _set(("control", "model_error", "damping_scale"), 1.0),
     ("control.model_error.damping_scale: unknown key; valid keys: mass_scale, "
      "stiffness_scale",)),
    ("unknown control key", _set(("control", "kp"), 1.0), ("control.kp: unknown key",)),
    ("missing gain", _delete(("control", "joint_kd_1_s")),
     ("control.joint_kd_1_s: missing required key (computed-torque damping gain",)),
    ("PD gains half given", _set(("control", "pd_kp_Nm_rad"), [1.0, 1.0]),
     ("control.pd_kd_Nms_rad: missing; pd_kp_Nm_rad and pd_kd_Nms_rad are given together",)),
    ("empty name", _set(("name",), " "), ("name = ' ': must not be empty",)),
    ("missing name", _delete(("name",)), ("name: missing required key",)),
]


@pytest.mark.parametrize("mutate, fragments", [c[1:] for c in ERROR_CASES],
                         ids=[c[0] for c in ERROR_CASES])
def test_invalid_dict_raises_with_path(mutate: Mutation, fragments: tuple[str, ...]) -> None:
    data = _paper_dict()
    mutate(data)
    error = _raises(data, "<dict>: ", *fragments)
    assert isinstance(error, ValueError)


@pytest.mark.parametrize("mutate, fragments", [c[1:] for c in ERROR_CASES[:8]],
                         ids=[c[0] for c in ERROR_CASES[:8]])
def test_invalid_file_names_file_and_path(
    mutate: Mutation, fragments: tuple[str, ...], tmp_path: Path
) -> None:
    yaml = pytest.importorskip("yaml")
    data = _paper_dict()
    mutate(data)
    path = _write(tmp_path, yaml.safe_dump(data), "bad_robot.yaml")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert "bad_robot.yaml" in message
    for fragment in fragments:
        assert fragment in message


def test_error_exposes_path_and_source(tmp_path: Path) -> None:
    path = _write(tmp_path, _yaml_path("paper_2link").read_text(encoding="utf-8").replace(
        "tip_mass_kg: 1.0             # hand", "tip_mass_kg: -1.0"), "paper_2link.yaml")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert info.value.path == "robot.links[1].tip_mass_kg"
    assert info.value.source == str(path)
    assert str(info.value) == f"{path}: robot.links[1].tip_mass_kg = -1.0: must be >= 0 (kg)"


def test_unknown_config_name_lists_available() -> None:
    with pytest.raises(ConfigError) as info:
        load_config("paper_3link")
    message = str(info.value)
    assert "paper_3link" in message
    for name in SHIPPED:
        assert name in message


def test_missing_file_names_file(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.yaml"
    with pytest.raises(ConfigError, match="nowhere.yaml"):
        load_config(path)


def test_yaml_syntax_error_names_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "name: x\nrobot: {base: [1, 2\n", "syntax.yaml")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert "syntax.yaml" in message
    assert "YAML" in message


def test_yaml_duplicate_key_is_an_error(tmp_path: Path) -> None:
    path = _write(tmp_path, "name: a\nname: b\n", "dup.yaml")
    with pytest.raises(ConfigError, match=r"dup\.yaml.*duplicate key"):
        load_config(path)


@pytest.mark.parametrize("text", ["", "- 1\n- 2\n"], ids=["empty", "list"])
def test_yaml_top_level_not_a_mapping(text: str, tmp_path: Path) -> None:
    path = _write(tmp_path, text, "top.yaml")
    with pytest.raises(ConfigError, match="top.yaml"):
        load_config(path)


def test_override_index_out_of_range() -> None:
    with pytest.raises(ConfigError, match=r"paper_2link\.yaml.*robot\.links.*out of range"):
        load_config("paper_2link", overrides={"robot": {"links": {5: {"tip_mass_kg": 1.0}}}})


def test_wrong_spec_type() -> None:
    with pytest.raises(ConfigError, match="expected a config name"):
        load_config(42)  # type: ignore[arg-type]
