"""Franka Research 3 (FR3): the arm's inertial parameters and the load limits, with their source.

Sources
-------
``[description]``
    ``franka_description`` (Franka Robotics, Apache 2.0), the FR3 URDF, arm without the hand:
    the ``<inertial>`` blocks of ``link1`` .. ``link7``. The same numbers ship with franky-sim
    1.0.4 as ``franky_sim/assets/fr3_clean.urdf``, which is what the tests load into pinocchio.
``[datasheet]``
    Franka Research 3 datasheet: payload 3 kg.

Frames
------
The URDF's frame of ``link i`` is the modified-DH frame ``i`` of :mod:`mocapwhip.robot.fr3`
(``joint i``'s origin is ``RotX(alpha_{i-1})`` after a translation by ``RotX(alpha_{i-1})
(a_{i-1}, 0, d_i)``, i.e. Craig's ``RotX . TransX . RotZ . TransZ`` with the ``TransZ`` moved
before the joint rotation, which it commutes with); ``link8`` is the flange 0.107 m along joint
7's axis. Every inertial block has ``rpy = 0``, so the centres of mass and the inertia tensors
below are expressed in those frames unchanged. A test checks the flange pose against
pinocchio's forward kinematics of the URDF.

What is not modelled
--------------------
The URDF's ``<dynamics>`` entries (joint damping, friction, motor inertia and gear ratio) are
not part of the rigid-body model: friction is compensated by the robot's joint controllers and
the rotor inertia acts on the motor side of the joint torque sensors, which is where the
torque limits apply. The base (``link0``) does not move and carries no joint torque.

All values are SI (kg, m, kg·m²); arrays are read-only.
"""

from __future__ import annotations


from .._arrays import readonly
__all__ = ["GRAVITY_M_S2", "LINK_MASS_KG", "LINK_COM_M", "LINK_INERTIA_KG_M2",
           "PAYLOAD_MAX_KG", "DEFAULT_TOOL_MASS_KG"]


def _sym(ixx: float, ixy: float, ixz: float, iyy: float, iyz: float,
         izz: float) -> list[list[float]]:
    return [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]


#: Gravitational acceleration (m/s^2) along the base's -z (pinocchio's and MuJoCo's default,
#: and the whip engine's).
GRAVITY_M_S2 = 9.81

#: Masses of links 1-7 (kg), shape (7,). [description]
LINK_MASS_KG = readonly([2.9274653454, 2.9355370338, 2.2449013699, 2.6155955791, 2.3271207594,
                    1.8170376524, 0.6271432862])

#: Centres of mass of links 1-7 in their own frames (m), shape (7, 3). [description]
LINK_COM_M = readonly([
    [0.0000004128, -0.0181251324, -0.0386035970],
    [0.0031828864, -0.0743221644, 0.0088146084],
    [0.0407015686, -0.0048200565, -0.0289730823],
    [-0.0459100965, 0.0630492960, -0.0085187868],
    [-0.0016039605, 0.0292536262, -0.0972965990],
    [0.0597131221, -0.0410294666, -0.0101692726],
    [0.0045225817, 0.0086261921, -0.0161633251],
])

#: Inertia tensors of links 1-7 about their centres of mass, in their own frames (kg·m²),
#: shape (7, 3, 3). [description]
LINK_INERTIA_KG_M2 = readonly([
    _sym(0.023927316485107913, 1.3317903455714081e-05, -0.00011404774918616684,
         0.0224821613275756, -0.0019950320628240115, 0.006350098258530016),
    _sym(0.041938946257609425, 0.00020257331521090626, 0.004077784227179924,
         0.02514514885014724, -0.0042252158006570156, 0.06170214472888839),
    _sym(0.02410142547240885, 0.002404694559042109, -0.002856269270114313,
         0.01974053266708178, -0.002104212683891874, 0.019044494482244823),
    _sym(0.03452998321913202, 0.01322552265982813, 0.01015142998484113,
         0.028881621933049058, -0.0009762833870704552, 0.04125471171146641),
    _sym(0.051610278463662895, -0.005715173387783472, -0.0035673167625872135,
         0.04787729713371481, 0.010673985108535986, 0.016423625579357254),
    _sym(0.005412333594383447, 0.006193456360285834, 0.0014219289306117652,
         0.014058329545509979, -0.0013140753741120031, 0.016080817924212554),
    _sym(0.00021092389150104718, -2.433299114461931e-05, 4.564480393778983e-05,
         0.00017718568002411474, 8.744070223226438e-05, 5.993190599659971e-05),
])

#: Largest mass (kg) the FR3 may carry at its flange. [datasheet]
PAYLOAD_MAX_KG = 3.0

#: Default mass (kg) of what is screwed to the flange besides the whip: a 3D-printed end-plate
#: (about 0.10 m long, PLA or PETG at 30-50 % infill, about 150 g) and its aluminium flange
#: adapter with the ISO 9409 screws (about 100 g), plus the whip's handle clamp (about 50 g),
#: modelled as a point mass at the tool point. 0.3 kg errs towards the heavy side of such
#: parts: a heavier tool raises the static torques, so the check is conservative.
DEFAULT_TOOL_MASS_KG = 0.3
