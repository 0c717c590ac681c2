"""The multibody plant of the cleaning unit and the moving wall (thesis Sec. 2.2.2, 3.1, 5.3).

``add_unit_and_wall`` parses ``models/cleaning_unit.sdf`` and ``models/wall.sdf`` into a
discrete SAP ``MultibodyPlant`` (the ball constraints that close the two loops need SAP), sets
the pads' point-contact stiffness and Hunt-Crossley dissipation from the contact parameters
(Drake combines the pad's and the wall's stiffness in series, so each gets 2 ke; a
linearisation of Hunt-Crossley at the operating force F0 gives a damping d F0 = be), and places
the unit and the wall at a consistent initial configuration.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.geometry import ProximityProperties, RoleAssign
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import BodyIndex

from ..config import ConfigError
from ..model.contact import ContactConfig
from . import kinematics
from .kinematics import MODELS_DIR, Geometry

PAD_RADIUS = 0.05  # m, radius of the spherical pad geometry in cleaning_unit.sdf


@dataclasses.dataclass
class UnitPlant:
    """Handles into the plant built by ``add_unit_and_wall``."""

    plant: object
    scene_graph: object
    unit: object        # ModelInstanceIndex of the cleaning unit
    wall: object        # ModelInstanceIndex of the two wall segments
    geometry: Geometry
    contact: ContactConfig
    nut_joints: tuple
    wall_joints: tuple
    unit_joints: dict   # name -> joint
    wall_face0: np.ndarray  # (2,) m, wall segment face positions at zero disturbance

    def unit_positions(self, x1: float, x2: float) -> dict:
        """Joint positions of the assembled unit at head pose (x1, x2)."""
        geom = self.geometry
        q1, q2 = kinematics.inverse(geom, x1, x2, check=False)
        l1, l2 = kinematics.link_vectors(geom, x1, x2, q1, q2)
        return {"x1": x1, "x2": x2, "q1": q1, "q2": q2,
                "hinge_1": math.atan2(l1[1], l1[0]), "hinge_2": math.atan2(l2[1], l2[0])}

    def set_unit_pose(self, context, x1: float, x2: float):
        """Set the unit's joints in ``context`` (a plant context) to pose (x1, x2), at rest."""
        for name, value in self.unit_positions(x1, x2).items():
            joint = self.unit_joints[name]
            joint.set_translation(context, value) if name in ("x1", "q1", "q2") \
                else joint.set_angle(context, value)
        self.plant.SetVelocities(context, self.unit, np.zeros(self.plant.num_velocities(self.unit)))

    def closure_error(self, context) -> float:
        """Largest distance (m) between a link tip and its nut: how well the loops are closed."""
        plant = self.plant
        err = 0.0
        for side in (1, 2):
            tip = plant.GetFrameByName(f"link_{side}_tip", self.unit).CalcPoseInWorld(context)
            nut = plant.GetBodyByName(f"nut_{side}", self.unit).EvalPoseInWorld(context)
            err = max(err, float(np.linalg.norm(tip.translation() - nut.translation())))
        return err


def _set_contact_properties(plant, scene_graph, contact: ContactConfig):
    """Give every collision geometry 2 ke and Hunt-Crossley d = be / F0 (series combination)."""
    inspector = scene_graph.model_inspector()
    for body_index in range(plant.num_bodies()):
        body = plant.get_body(BodyIndex(body_index))
        for geometry_id in plant.GetCollisionGeometriesForBody(body):
            old = inspector.GetProximityProperties(geometry_id)
            props = ProximityProperties(old)
            props.UpdateProperty("material", "point_contact_stiffness", 2.0 * contact.stiffness)
            props.UpdateProperty("material", "hunt_crossley_dissipation",
                                 contact.damping / contact.operating_force)
            props.UpdateProperty("material", "coulomb_friction",
                                 CoulombFriction(contact.friction, contact.friction))
            scene_graph.AssignRole(plant.get_source_id(), geometry_id, props, RoleAssign.kReplace)


def _check_model_matches(plant, unit, geom: Geometry):
    """The SDF dimensions must agree with the Geometry the controllers use."""
    context = plant.CreateDefaultContext()
    hinge = plant.GetBodyByName("link_1", unit).EvalPoseInWorld(context).translation()
    tip = plant.GetFrameByName("link_1_tip", unit).GetFixedPoseInBodyFrame().translation()
    checks = {"b": hinge[1], "l": float(np.linalg.norm(tip))}
    for name, value in checks.items():
        if abs(value - getattr(geom, name)) > 1e-9:
            raise ConfigError(f"models/cleaning_unit.sdf has {name}={value} but the geometry has "
                             f"{name}={getattr(geom, name)}; edit one so they agree")


def add_unit_and_wall(builder, geometry: Geometry | None = None, contact: ContactConfig | None = None,
                      time_step: float = 1e-3, initial_pose=(0.275, 0.0),
                      initial_force: float = 30.0) -> UnitPlant:
    """Add the cleaning unit and the wall to ``builder`` and return handles.

    Parameters
    ----------
    time_step : float
        Discrete plant step (s); SAP with the lagged contact approximation.
    initial_pose : (x1, x2)
        Head pose (m, rad) at t = 0; the unit starts at rest there.
    initial_force : float
        Contact force (N) on each pad at t = 0: the wall faces are placed so that the unit at
        ``initial_pose`` presses with this force (0 = the pads just touch).
    """
    geometry = geometry or Geometry.default()
    contact = contact or ContactConfig()
    config = MultibodyPlantConfig(time_step=time_step, discrete_contact_approximation="lagged",
                                  contact_model="point")
    plant, scene_graph = AddMultibodyPlant(config, builder)
    parser = Parser(plant)
    (unit,) = parser.AddModels(str(MODELS_DIR / "cleaning_unit.sdf"))
    (wall,) = parser.AddModels(str(MODELS_DIR / "wall.sdf"))
    _set_contact_properties(plant, scene_graph, contact)
    plant.Finalize()
    _check_model_matches(plant, unit, geometry)

    unit_joints = {name: plant.GetJointByName(name, unit)
                   for name in ("x1", "x2", "q1", "q2", "hinge_1", "hinge_2")}
    wall_joints = (plant.GetJointByName("wall_1", wall), plant.GetJointByName("wall_2", wall))
    x1, x2 = initial_pose
    h = np.array(kinematics.ends_from_pose(geometry, x1, x2))
    wall_face0 = h + PAD_RADIUS - initial_force / contact.stiffness
    handles = UnitPlant(plant, scene_graph, unit, wall, geometry, contact,
                        (unit_joints["q1"], unit_joints["q2"]), wall_joints, unit_joints, wall_face0)
    for name, value in handles.unit_positions(x1, x2).items():
        joint = unit_joints[name]
        if name in ("x1", "q1", "q2"):
            joint.set_default_translation(value)
        else:
            joint.set_default_angle(value)
    for joint, face in zip(wall_joints, wall_face0):
        joint.set_default_translation(face)
    return handles
