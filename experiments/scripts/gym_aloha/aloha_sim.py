"""gym-aloha's two ALOHA tasks, stepped without rendering.

gym-aloha's `AlohaEnv.step` renders three 480x640 cameras inside every observation
(about 280 ms a step on a 2-core CPU, against about 0.1 ms of physics). The classes here
build the same dm_control environment from gym-aloha's own XML, task classes and pose
samplers, with observations that hold state only; a camera is rendered when a caller
asks, at the size it asks. `test_sim.py` checks that the physics and rewards equal
gym-aloha's own environment step for step.

Seeding follows `AlohaEnv.reset(seed)`: the object poses come from
`gym_aloha.utils.sample_box_pose(seed)` / `sample_insertion_pose(seed)`.
"""

import collections
import os

# MuJoCo renders offscreen through EGL (Mesa's software EGL when there is no GPU); the
# OSMesa backend does not render gym-aloha's scene on this project's machines.
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from dm_control import mujoco  # noqa: E402
from dm_control.rl import control  # noqa: E402
from gym_aloha import constants  # noqa: E402
from gym_aloha.tasks import sim as joint_tasks  # noqa: E402
from gym_aloha.tasks import sim_end_effector as ee_tasks  # noqa: E402
from gym_aloha.utils import sample_box_pose, sample_insertion_pose  # noqa: E402

TASKS = ("transfer_cube", "insertion")
# gym-aloha registers both tasks with this episode limit (gym_aloha/__init__.py).
MAX_EPISODE_STEPS = 300
# The task's reward when it is done; gym-aloha's `is_success` is `reward == 4`.
MAX_REWARD = 4
FPS = round(1.0 / constants.DT)
CAMERA = "top"
# The instruction written into the dataset (LeRobot's `task`) and sent with every
# request; short enough for the small presets' 12 text positions.
INSTRUCTIONS = {
    "transfer_cube": "transfer the red cube to the left arm",
    "insertion": "insert the red peg into the blue socket",
}


def _state_only(task_class):
    """A subclass of a gym-aloha task whose observation is the state without images."""

    class StateOnly(task_class):
        def get_observation(self, physics):
            obs = collections.OrderedDict()
            obs["qpos"] = self.get_qpos(physics)
            obs["qvel"] = self.get_qvel(physics)
            obs["env_state"] = self.get_env_state(physics)
            return obs

    StateOnly.__name__ = f"StateOnly{task_class.__name__}"
    return StateOnly


def object_poses(task: str, seed: int) -> np.ndarray:
    """The object poses `AlohaEnv.reset(seed)` places: 7 numbers per object."""
    if task == "transfer_cube":
        return sample_box_pose(seed)
    if task == "insertion":
        return np.concatenate(sample_insertion_pose(seed))
    raise ValueError(f"unknown task {task!r}: expected one of {TASKS}")


def _environment(physics, task):
    # As gym_aloha.env.AlohaEnv._make_env_task builds it: the time limit is the caller's.
    return control.Environment(
        physics,
        task,
        float("inf"),
        control_timestep=constants.DT,
        n_sub_steps=None,
        flat_observation=False,
    )


class JointSim:
    """A gym-aloha task under 14-D joint-position control (the benchmark's action space)."""

    def __init__(self, task: str):
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}: expected one of {TASKS}")
        self.task_name = task
        xml = constants.ASSETS_DIR / f"bimanual_viperx_{task}.xml"
        task_class = joint_tasks.TransferCubeTask if task == "transfer_cube" else joint_tasks.InsertionTask
        self.env = _environment(mujoco.Physics.from_xml_path(str(xml)), _state_only(task_class)())

    @property
    def physics(self):
        return self.env.physics

    def reset(self, seed: int) -> np.ndarray:
        """Places the objects for `seed` as gym-aloha does and returns the 14-D state."""
        self.env.task.random.seed(seed)
        self.env.task._random = np.random.RandomState(seed)
        # gym-aloha's tasks read the poses from this module-level slot at reset.
        joint_tasks.BOX_POSE[0] = object_poses(self.task_name, seed)
        return self.env.reset().observation["qpos"].copy()

    def step(self, action: np.ndarray):
        """One 50 Hz control step; returns (14-D state, reward)."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (14,) or not np.all(np.isfinite(action)):
            raise ValueError(f"an ALOHA action is 14 finite numbers, got shape {action.shape}: {action}")
        ts = self.env.step(action)
        return ts.observation["qpos"].copy(), float(ts.reward)

    def render(self, height: int, width: int, camera: str = CAMERA) -> np.ndarray:
        """The camera's image, uint8 [height, width, 3]."""
        return self.env.physics.render(height=height, width=width, camera_id=camera)


class EndEffectorSim:
    """transfer_cube under end-effector (mocap) control, for scripted demonstrations.

    Actions are 16 numbers: per arm the gripper link's position (3), its orientation as
    a quaternion (4) and the normalised gripper opening (0 closed, 1 open).
    """

    def __init__(self, task: str = "transfer_cube"):
        if task != "transfer_cube":
            raise ValueError(f"the end-effector simulation supports transfer_cube only, not {task!r}")
        self.task_name = task
        xml = constants.ASSETS_DIR / "bimanual_viperx_end_effector_transfer_cube.xml"
        pose = [None]

        class Placed(_state_only(ee_tasks.TransferCubeEndEffectorTask)):
            def initialize_episode(self, physics):
                # gym-aloha's version samples an unseeded pose; use the seed's instead.
                self.initialize_robots(physics)
                start = physics.model.name2id("red_box_joint", "joint")
                np.copyto(physics.data.qpos[start : start + 7], pose[0])
                ee_tasks.base.Task.initialize_episode(self, physics)

        self._pose = pose
        self.env = _environment(mujoco.Physics.from_xml_path(str(xml)), Placed())

    @property
    def physics(self):
        return self.env.physics

    def reset(self, seed: int) -> np.ndarray:
        self._pose[0] = object_poses(self.task_name, seed)
        return self.env.reset().observation["qpos"].copy()

    def mocap_poses(self) -> tuple:
        """Each arm's mocap (position, quaternion) as the episode starts."""
        d = self.env.physics.data
        return tuple((d.mocap_pos[i].copy(), d.mocap_quat[i].copy()) for i in range(2))

    def step(self, action: np.ndarray):
        ts = self.env.step(np.asarray(action, dtype=np.float64))
        return ts.observation["qpos"].copy(), float(ts.reward)

    def gripper_commands(self) -> np.ndarray:
        """The two grippers' normalised commands now in the actuators (left, right)."""
        ctrl = self.env.physics.data.ctrl
        return np.array(
            [
                constants.normalize_puppet_gripper_position(ctrl[0]),
                constants.normalize_puppet_gripper_position(ctrl[2]),
            ]
        )
