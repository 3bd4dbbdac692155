"""A scripted transfer-cube demonstrator on gym-aloha's end-effector simulation.

The right gripper tilts down over the cube, closes on it, lifts it to a meeting point
above the table's centre and holds it there; the left gripper comes in level from the
left, closes on the cube's free side, and the right gripper lets go and backs away.
Each arm follows straight lines between timed waypoints (position, orientation, gripper
opening), written from the cube's position at reset: the scripted policy sees the
simulator's object pose, which a learned policy never does.
"""

import numpy as np
from scipy.spatial.transform import Rotation

# Where the cube changes hands (the mocap targets sit about 2.5 cm beyond the fingertips).
MEET = np.array([0.0, 0.5, 0.25])
# The right gripper's tilt over the cube, about its own y axis, and the left gripper's
# roll for the hand-over, about its own x axis, so that its fingers close vertically.
PICK_TILT_DEG = -60.0
RECEIVE_ROLL_DEG = 90.0
# Heights of the right gripper's target above the cube's centre: over it, and the grasp.
ABOVE = 0.08
GRASP = -0.045
OPEN, CLOSED = 1.0, 0.0
# When the left gripper starts following the cube, and when it has closed on it.
RECEIVE_FROM, HOLD_FROM = 200, 255
# The left gripper's target relative to the cube as it closes.
RECEIVE_AT = np.array([0.02, 0.0, 0.0])


def _turn(quat_wxyz: np.ndarray, axis: str, degrees: float) -> np.ndarray:
    """`quat_wxyz` followed by a turn about one of its own axes (MuJoCo's w-first order)."""
    q = Rotation.from_quat(np.roll(quat_wxyz, -1)) * Rotation.from_euler(axis, degrees, degrees=True)
    return np.roll(q.as_quat(), 1)


def _interpolate(waypoints, step: int) -> np.ndarray:
    """The pose at `step` on the straight line between the two waypoints around it."""
    for (t0, p0), (t1, p1) in zip(waypoints, waypoints[1:]):
        if t0 <= step <= t1:
            a = (step - t0) / (t1 - t0)
            pose = (1 - a) * p0 + a * p1
            pose[3:7] /= np.linalg.norm(pose[3:7])
            return pose
    return waypoints[-1][1].copy()


def _pose(xyz, quat, gripper) -> np.ndarray:
    return np.concatenate([np.asarray(xyz, float), np.asarray(quat, float), [gripper]])


class TransferCubeScript:
    """Actions for one episode, from the cube's position and the arms' start poses."""

    def __init__(self, cube_xyz: np.ndarray, start_left, start_right):
        (left_xyz, left_quat), (right_xyz, right_quat) = start_left, start_right
        cube = np.asarray(cube_xyz, float)
        pick = _turn(right_quat, "y", PICK_TILT_DEG)
        receive = _turn(left_quat, "x", RECEIVE_ROLL_DEG)
        # Right: over the cube, down, close, up to the meeting point, hold, let go, away.
        self.right = [
            (0, _pose(right_xyz, right_quat, CLOSED)),
            (90, _pose(cube + [0, 0, ABOVE], pick, OPEN)),
            (130, _pose(cube + [0, 0, GRASP], pick, OPEN)),
            (170, _pose(cube + [0, 0, GRASP], pick, CLOSED)),
            (200, _pose(MEET + [0.05, 0, 0], pick, CLOSED)),
            (220, _pose(MEET, pick, CLOSED)),
            (260, _pose(MEET, pick, CLOSED)),
            (285, _pose(MEET, pick, OPEN)),
            (300, _pose(MEET + [0.05, 0, 0], pick, OPEN)),
        ]
        # Left: rolled and open to the left of the meeting point; then in to wherever the
        # right gripper holds the cube, closing on its free side, and hold still.
        self.left = [
            (0, _pose(left_xyz, left_quat, CLOSED)),
            (100, _pose(MEET + [-0.12, 0, -0.02], receive, OPEN)),
            (RECEIVE_FROM, _pose(MEET + [-0.12, 0, -0.02], receive, OPEN)),
        ]
        # From RECEIVE_FROM on, offsets from the cube's position as the simulation reports it.
        self.left_at_cube = [
            (RECEIVE_FROM, _pose([-0.12, 0, 0], receive, OPEN)),
            (235, _pose(RECEIVE_AT, receive, OPEN)),
            (HOLD_FROM, _pose(RECEIVE_AT, receive, CLOSED)),
        ]
        self._held_cube = None

    def action(self, step: int, cube_now: np.ndarray) -> np.ndarray:
        """The 16-D end-effector action at `step` (left arm first, as the simulation takes),
        given the cube's position now."""
        if step < RECEIVE_FROM:
            left = _interpolate(self.left, step)
        else:
            if step <= HOLD_FROM or self._held_cube is None:
                self._held_cube = np.asarray(cube_now, float).copy()
            left = _interpolate(self.left_at_cube, step)
            left[:3] += self._held_cube
        return np.concatenate([left, _interpolate(self.right, step)])
