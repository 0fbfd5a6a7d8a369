"""The pushing scene as a Drake MultibodyPlant + SceneGraph.

Shared by the optimizer's engine (``engines.drake``) and the Simulator
replay. Contact parameters come from ``Settings``: each geometry gets its body's
friction coefficient, point stiffness and Hunt-Crossley dissipation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    AddContactMaterial,
    CollisionFilterDeclaration,
    GeometrySet,
    ProximityProperties,
    RoleAssign,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig

from drake_cito import resources as models
from drake_cito.settings import Settings
from drake_cito.task import TORQUE_LIMITS_NM, Task


@dataclass
class DrakeScene:
    """Handles into a built scene."""

    plant: object
    scene_graph: object
    robot: object  # ModelInstanceIndex
    cube: object   # ModelInstanceIndex
    table: object  # ModelInstanceIndex


def add_scene(builder, task: Task, settings: Settings,
              offset_W: np.ndarray | None = None, robot_gravity: bool = True) -> DrakeScene:
    """Adds the plant and scene graph to a DiagramBuilder and finalises the plant.

    Each arm joint gets an actuator carrying its reflected rotor inertia and its torque
    limit (``TORQUE_LIMITS_NM``): the plant clamps the actuation input at it, which the
    Simulator worlds drive with the whole arm torque; the optimizer's engine fixes the
    actuation to zero, applies its torques through the generalized force port and clips
    them itself at the same limits (``effort_limits``). offset_W [m] shifts the
    arm base and the table (recordings show two engines side by side with it).
    robot_gravity=False leaves gravity off the arm (the cube keeps it), for a
    caller that would otherwise cancel it exactly with its own compensation.
    """
    off = np.zeros(3) if offset_W is None else np.asarray(offset_W, dtype=float)
    config = MultibodyPlantConfig(
        time_step=settings.time_step_s,
        discrete_contact_approximation=settings.discrete_contact_approximation,
        use_sampled_output_ports=False)
    plant, scene_graph = AddMultibodyPlant(config, builder)
    parser = Parser(plant)
    parser.package_map().Add(models.PACKAGE_NAME, str(models.models_dir()))
    (robot,) = parser.AddModels(url=models.SAWYER_URL)
    (cube,) = parser.AddModels(url=models.CUBE_URL)
    (table,) = parser.AddModels(url=models.TABLE_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("right_arm_base_link", robot),
                     RigidTransform(off))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table_top", table),
                     RigidTransform(np.asarray(task.table_top_W, dtype=float) + off))
    plant.SetDefaultFloatingBaseBodyPose(plant.GetBodyByName("cube", cube),
                                 RigidTransform(np.asarray(task.object_position_W, dtype=float)))

    for i, (armature, limit) in enumerate(zip(settings.joint_armature_kg_m2,
                                              TORQUE_LIMITS_NM, strict=True)):
        joint = plant.GetJointByName(f"right_j{i}", robot)
        actuator = plant.AddJointActuator(f"right_j{i}", joint, float(limit))
        actuator.set_default_rotor_inertia(armature)
        actuator.set_default_gear_ratio(1.0)

    if not robot_gravity:
        plant.mutable_gravity_field().set_enabled(robot, False)

    inspector = scene_graph.model_inspector()
    mu_r, mu_o, mu_t = settings.friction_robot, settings.friction_object, settings.friction_table

    def geometries(instance):
        ids = []
        for body_index in plant.GetBodyIndices(instance):
            ids += plant.GetCollisionGeometriesForBody(plant.get_body(body_index))
        return ids

    groups = {"robot": (geometries(robot), mu_r), "cube": (geometries(cube), mu_o),
              "table": (geometries(table), mu_t)}
    for ids, mu in groups.values():
        for gid in ids:
            props = ProximityProperties()
            AddContactMaterial(
                dissipation=settings.hunt_crossley_dissipation_s_per_m,
                point_stiffness=settings.point_contact_stiffness_N_per_m,
                friction=CoulombFriction(mu, mu), properties=props)
            scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)
    plant.Finalize()

    cube_box = [g for g in groups["cube"][0] if not isinstance(inspector.GetShape(g), Sphere)]
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration()
        .ExcludeBetween(GeometrySet(cube_box), GeometrySet(groups["table"][0]))
        .ExcludeWithin(GeometrySet(groups["robot"][0])))
    return DrakeScene(plant=plant, scene_graph=scene_graph, robot=robot, cube=cube, table=table)


def effort_limits(plant, robot) -> np.ndarray:
    """The torque limits of the arm's actuators in a built scene, shape (7,) [N m], in the
    order of the joints right_j0 ... right_j6 (the plant's robot velocities)."""
    return np.array([plant.GetJointActuatorByName(f"right_j{i}", robot).effort_limit()
                     for i in range(len(TORQUE_LIMITS_NM))])


def torque_clipped(tau: np.ndarray, limits: np.ndarray) -> bool:
    """Whether the plant clamps the arm torque tau (7,) [N m] a step applies: any joint's
    beyond its limit; limits: ``effort_limits`` (7,) [N m]. MuJoCo's is
    ``mujoco_scene.clipped``."""
    return bool(np.any(np.abs(tau) > limits))
