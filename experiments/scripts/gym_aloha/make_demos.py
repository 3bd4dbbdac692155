"""Scripted transfer-cube demonstrations for gym-aloha, written as a LeRobot v3.0 dataset
with the real `lerobot` package's writer.

Each attempt runs the scripted policy (scripted_policy.py) from one seed's cube pose in
the joint-position simulation, the benchmark's action space, with gym-aloha's
end-effector simulation in lockstep as the arms' inverse kinematics. Only successful
attempts are kept; a success is run again with the `top` camera rendered for the dataset
(the physics is deterministic, so it is the same episode).

    ~/.cache/vlia-venvs/lerobot/bin/python experiments/scripts/gym_aloha/make_demos.py \\
        datasets/gym_aloha_transfer_cube --episodes 50 --height 240 --width 320

Seeds count up from --first-seed (default 0); the evaluation's seeds start at 100000 so
the two never share a cube pose. The last line printed is a JSON summary with the
scripted policy's success rate (also written to OUT/../<name>.demos.json).
"""

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import aloha_sim  # noqa: E402
from scripted_policy import TransferCubeScript  # noqa: E402


def scripted_episode(ee: aloha_sim.EndEffectorSim, sim: aloha_sim.JointSim, seed: int, size=None):
    """One scripted episode in the joint-position simulation, the benchmark's.

    The end-effector simulation runs in lockstep as the arms' inverse kinematics: each
    step the script's command moves its mocap-welded arms, and their joint positions
    (with the grippers as commanded) are the joint simulation's action. The script
    reads the cube where the joint simulation has it, so the hand-over follows the cube
    the benchmark moves. Returns (states, actions, images or None, first success step).
    """
    ee.reset(seed)
    state = sim.reset(seed)
    left, right = ee.mocap_poses()
    script = TransferCubeScript(aloha_sim.object_poses("transfer_cube", seed)[:3], left, right)
    states, actions, images, first_success = [], [], [], None
    for step in range(aloha_sim.MAX_EPISODE_STEPS):
        states.append(state.astype(np.float32))
        if size is not None:
            images.append(sim.render(*size))
        command = script.action(step, sim.physics.named.data.xpos["box"])
        qpos, _ = ee.step(command)
        action = qpos.astype(np.float32)
        action[6], action[13] = command[7], command[15]
        actions.append(action)
        state, reward = sim.step(action)
        if reward == aloha_sim.MAX_REWARD and first_success is None:
            first_success = step
    return np.stack(states), np.stack(actions), (images if size is not None else None), first_success


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", type=Path, help="the dataset folder to write (must not exist unless --force)")
    ap.add_argument("--episodes", type=int, default=50, help="successful episodes to keep")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--max-attempts", type=int, default=None, help="give up after this many seeds")
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--force", action="store_true", help="replace an existing dataset")
    a = ap.parse_args()
    if a.episodes < 1:
        sys.exit("--episodes must be at least 1")
    if not (16 <= a.height <= 480 and 16 <= a.width <= 640) or a.height % 2 or a.width % 2:
        sys.exit(f"--height/--width {a.height}x{a.width}: even sizes up to gym-aloha's 480x640, at least 16")
    if a.first_seed < 0 or a.first_seed + (a.max_attempts or 0) > 100_000:
        sys.exit("demonstration seeds must stay below 100000, where the evaluation's begin")
    if a.out.exists() and not a.force:
        sys.exit(f"{a.out} exists: pass --force to replace it")

    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from tqdm import tqdm

    max_attempts = a.max_attempts or 4 * a.episodes
    # Written beside the destination and moved into place at the end: a failed or
    # interrupted run leaves the previous dataset (if any) as it was.
    partial = a.out.with_name(a.out.name + ".partial")
    if partial.exists():
        shutil.rmtree(partial)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    features = {
        "observation.images.top": {
            "dtype": "video",
            "shape": (a.height, a.width, 3),
            "names": ["height", "width", "channels"],
        },
        "observation.state": {"dtype": "float32", "shape": (14,), "names": list(aloha_sim.constants.JOINTS)},
        "action": {"dtype": "float32", "shape": (14,), "names": list(aloha_sim.constants.ACTIONS)},
    }
    dataset = LeRobotDataset.create(
        repo_id="local/gym_aloha_transfer_cube_scripted",
        fps=aloha_sim.FPS,
        root=partial,
        features=features,
        use_videos=True,
        robot_type="aloha",
    )
    ee = aloha_sim.EndEffectorSim()
    sim = aloha_sim.JointSim("transfer_cube")
    instruction = aloha_sim.INSTRUCTIONS["transfer_cube"]
    attempts, kept_seeds, success_steps = 0, [], []
    bar = tqdm(total=a.episodes, desc="demonstrations", unit="episode")
    for seed in range(a.first_seed, a.first_seed + max_attempts):
        if len(kept_seeds) == a.episodes:
            break
        attempts += 1
        # Without images first (fast); a success is run again, deterministically, with them.
        if scripted_episode(ee, sim, seed)[3] is None:
            continue
        states, actions, images, first_success = scripted_episode(ee, sim, seed, size=(a.height, a.width))
        for state, image, action in zip(states, images, actions):
            dataset.add_frame(
                {
                    "observation.images.top": image,
                    "observation.state": state,
                    "action": action,
                    "task": instruction,
                }
            )
        dataset.save_episode()
        kept_seeds.append(seed)
        success_steps.append(first_success)
        bar.update(1)
        bar.set_postfix(attempts=attempts)
    bar.close()
    dataset.finalize()
    kept = len(kept_seeds)
    if kept < a.episodes:
        shutil.rmtree(partial)
        sys.exit(f"only {kept} of {attempts} attempts succeeded, {a.episodes} were asked for: raise --max-attempts")
    if a.out.exists():
        shutil.rmtree(a.out)
    os.replace(partial, a.out)
    summary = {
        "task": "transfer_cube",
        "episodes": kept,
        "attempts": attempts,
        "seeds": [a.first_seed, a.first_seed + attempts - 1],
        "scripted_success_rate": kept / attempts,
        "median_first_success_step": float(np.median(success_steps)),
        "frames_per_episode": aloha_sim.MAX_EPISODE_STEPS,
        "camera": {"name": "top", "height": a.height, "width": a.width},
        "kept_seeds": kept_seeds,
    }
    (a.out.parent / f"{a.out.name}.demos.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
