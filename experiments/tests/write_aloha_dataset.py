"""Writes a small ALOHA-like LeRobot v3.0 dataset with the real `lerobot` package, the way
a robot's recording would arrive: three 480x640 video cameras, 14-D state and action, no
gaze, two tasks.

    python write_aloha_dataset.py OUT_DIR [--episodes 2] [--frames 12] [--height 480 --width 640]

Run by experiments/tests/real_robot_data.rs in the lerobot venv; the "Your own robot"
guide (docs/your-robot.md) uses it to make a dataset to try the commands on, and
vlia-train's letterbox_load bench to compare 480x640 frames with pre-resized ones.
"""

import argparse
import os
import shutil
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")

import numpy as np  # noqa: E402

CAMERAS = ["cam_high", "cam_left_wrist", "cam_right_wrist"]
HEIGHT, WIDTH = 480, 640
FPS = 50
TASKS = ["transfer the cube to the left arm", "pick up the cube"]


def camera_image(camera: int, episode: int, frame: int, height: int, width: int) -> np.ndarray:
    """A ramp with a bright square that moves with the frame (smooth, so the codec keeps
    it), drawn at 480x640 and scaled to the requested size."""
    y = np.arange(height)[:, None, None] * HEIGHT // height
    x = np.arange(width)[None, :, None] * WIDTH // width
    c = np.arange(3)[None, None, :]
    image = (y // 4 + x // 6 + 50 * c + 30 * camera + 10 * episode) % 200
    top, left = 100 + 8 * frame, 150 + 20 * camera
    square = (y >= top) & (y < top + 80) & (x >= left) & (x < left + 80)
    image = np.where(square, 250, image)
    return np.broadcast_to(image, (height, width, 3)).astype(np.uint8).copy()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--height", type=int, default=HEIGHT)
    ap.add_argument("--width", type=int, default=WIDTH)
    a = ap.parse_args()

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(a.out)
    if root.exists():
        shutil.rmtree(root)
    image = {"dtype": "video", "shape": (a.height, a.width, 3), "names": ["height", "width", "channels"]}
    features = {f"observation.images.{c}": dict(image) for c in CAMERAS}
    features["observation.state"] = {"dtype": "float32", "shape": (14,), "names": None}
    features["action"] = {"dtype": "float32", "shape": (14,), "names": None}
    ds = LeRobotDataset.create(
        repo_id="local/aloha_three_cameras",
        fps=FPS,
        root=root,
        features=features,
        use_videos=True,
        robot_type="aloha",
    )
    joints = np.linspace(-0.5, 0.5, 14, dtype=np.float32)
    for episode in range(a.episodes):
        for frame in range(a.frames):
            t = np.float32(frame / a.frames)
            state = (joints * (1 + t) + 0.05 * episode).astype(np.float32)
            # Grippers (dims 6 and 13) in [0, 1], as ALOHA's.
            state[6] = state[13] = t
            row = {
                f"observation.images.{c}": camera_image(i, episode, frame, a.height, a.width)
                for i, c in enumerate(CAMERAS)
            }
            row["observation.state"] = state
            row["action"] = (state + 0.02).astype(np.float32)
            row["action"][6] = row["action"][13] = min(1.0, float(t) + 0.1)
            row["task"] = TASKS[episode % len(TASKS)]
            ds.add_frame(row)
        ds.save_episode()
    ds.finalize()
    print(f"wrote {root}: {a.episodes} episodes of {a.frames} frames, cameras {CAMERAS} at {a.height}x{a.width}")


if __name__ == "__main__":
    main()
