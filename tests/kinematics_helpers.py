"""Forward kinematics the scenario and IK tests read end-effector positions with."""

import numpy as np
import pinocchio as pin

from dynamics.robot import RobotModel


def ee_position(robot: RobotModel, frame: str, q: np.ndarray) -> np.ndarray:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.frame_id(frame)].translation.copy()
