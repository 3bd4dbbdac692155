"""Evaluates a policy served over openpi's websocket protocol on gym-aloha episodes.

The loop is the one openpi's ALOHA-sim example runs against its server: the client
sends the `top` camera (as `cam_high`, CHW uint8), the 14-D joint state and the task's
instruction, receives an action chunk, and executes its first --replan actions before
asking again. The camera is rendered only when the policy is asked, at the dataset's
size. An episode succeeds when the task's reward reaches 4 within gym-aloha's 300-step
limit (gym-aloha's `is_success`); it ends there, as gym-aloha's `terminated` ends it.

    # against a running server
    vlia serve --checkpoint CKPT --port 8000 &
    ~/.cache/vlia-venvs/gym-aloha/bin/python experiments/scripts/gym_aloha/evaluate.py \\
        --port 8000 --episodes 50 --out runs/gym-aloha-eval
    # or let the script start and stop `vlia serve` itself
    ... evaluate.py --checkpoint CKPT --vlia target/release/vlia --episodes 50 --out DIR

Seeds are --first-seed (default 100000, past every demonstration seed) and up, the same
for every policy. OUT gets results.json (success count and rate with a Wilson
interval, per-episode rewards) and videos of the first --videos episodes.
"""

import argparse
import json
import math
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import aloha_sim  # noqa: E402

FIRST_EVAL_SEED = 100_000


def wilson(successes: int, n: int, z: float = 1.959964) -> tuple:
    """The Wilson score interval of a binomial proportion (95% by default)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(vlia: str, checkpoint: Path, port: int, timeout_s: float = 120.0):
    """Starts `vlia serve` and waits until its health check answers."""
    import urllib.request

    server = subprocess.Popen(
        [vlia, "serve", "--checkpoint", str(checkpoint), "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if server.poll() is not None:
            sys.exit(f"vlia serve exited with {server.returncode}: {server.stderr.read().strip()}")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=1) as r:
                if r.status == 200:
                    return server
        except OSError:
            time.sleep(0.2)
    server.kill()
    sys.exit(f"vlia serve did not answer on port {port} within {timeout_s:.0f} s")


def run_episode(client, sim, seed, instruction, size, replan, video_size=None):
    """One episode; returns its record and, with `video_size`, a frame per step."""
    state = sim.reset(seed)
    rewards, frames, queries, infer_ms = [], [], 0, []
    chunk, used = None, 0
    for step in range(aloha_sim.MAX_EPISODE_STEPS):
        if video_size is not None:
            frames.append(sim.render(*video_size))
        if chunk is None or used == replan:
            image = np.ascontiguousarray(sim.render(*size).transpose(2, 0, 1))
            reply = client.infer(
                {"images": {"cam_high": image}, "state": state.astype(np.float32), "prompt": instruction}
            )
            chunk = np.asarray(reply["actions"])
            if chunk.ndim != 2 or chunk.shape[1] != 14 or chunk.shape[0] < replan:
                sys.exit(f"the server answered actions of shape {chunk.shape}; expected [>= {replan}, 14]")
            infer_ms.append(float(reply.get("server_timing", {}).get("infer_ms", float("nan"))))
            queries += 1
            used = 0
        state, reward = sim.step(chunk[used])
        used += 1
        rewards.append(reward)
        if reward == aloha_sim.MAX_REWARD:
            break
    record = {
        "seed": seed,
        "success": rewards[-1] == aloha_sim.MAX_REWARD,
        "steps": len(rewards),
        "max_reward": max(rewards),
        "sum_reward": float(sum(rewards)),
        "queries": queries,
        "median_infer_ms": float(np.median(infer_ms)),
    }
    return record, frames


def write_video(path: Path, frames, fps: int):
    """An H.264 MP4 through imageio's ffmpeg, written beside and moved into place."""
    import imageio.v2 as imageio

    partial = path.with_name(path.stem + ".partial.mp4")
    with imageio.get_writer(partial, fps=fps, codec="libx264", macro_block_size=1, quality=7) as w:
        for frame in frames:
            w.append_data(frame)
    os.replace(partial, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="transfer_cube", choices=aloha_sim.TASKS)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--first-seed", type=int, default=FIRST_EVAL_SEED)
    ap.add_argument("--replan", type=int, default=10, help="actions executed from each chunk")
    ap.add_argument("--height", type=int, default=240, help="camera height sent to the policy")
    ap.add_argument("--width", type=int, default=320, help="camera width sent to the policy")
    ap.add_argument("--videos", type=int, default=2, help="episodes to write as videos")
    ap.add_argument("--out", type=Path, required=True, help="folder for results.json and videos")
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=None, help="a running server's port")
    ap.add_argument("--checkpoint", type=Path, default=None, help="start `vlia serve` on this checkpoint")
    ap.add_argument("--vlia", default="vlia", help="the vlia binary for --checkpoint")
    ap.add_argument("--label", default=None, help="the policy's name in results.json")
    ap.add_argument(
        "--scripted",
        action="store_true",
        help="evaluate the scripted demonstrator instead (it reads the cube's pose: a privileged reference)",
    )
    a = ap.parse_args()
    if a.scripted:
        return evaluate_scripted(a)
    if (a.port is None) == (a.checkpoint is None):
        sys.exit("pass exactly one of --port (a running server) and --checkpoint (start one)")
    if a.episodes < 1 or not 1 <= a.replan <= aloha_sim.MAX_EPISODE_STEPS:
        sys.exit("--episodes must be at least 1 and --replan between 1 and 300")
    if a.checkpoint is not None and not a.checkpoint.is_file():
        sys.exit(f"--checkpoint {a.checkpoint}: no such file")

    from openpi_client import websocket_client_policy
    from tqdm import tqdm

    a.out.mkdir(parents=True, exist_ok=True)
    server = None
    port = a.port
    if a.checkpoint is not None:
        port = free_port()
        server = start_server(a.vlia, a.checkpoint, port)
    try:
        client = websocket_client_policy.WebsocketClientPolicy(host=a.host, port=port)
        metadata = client.get_server_metadata()
        horizon = int(metadata["action_horizon"])
        if a.replan > horizon:
            sys.exit(f"--replan {a.replan} is more than the policy's chunk of {horizon} actions")
        sim = aloha_sim.JointSim(a.task)
        instruction = aloha_sim.INSTRUCTIONS[a.task]
        records = []
        bar = tqdm(range(a.first_seed, a.first_seed + a.episodes), desc=f"{a.task} episodes", unit="episode")
        for index, seed in enumerate(bar):
            video = (a.height, a.width) if index < a.videos else None
            record, frames = run_episode(client, sim, seed, instruction, (a.height, a.width), a.replan, video)
            records.append(record)
            if frames:
                name = f"episode_{seed}_{'success' if record['success'] else 'failure'}.mp4"
                write_video(a.out / name, frames, aloha_sim.FPS)
            bar.set_postfix(successes=sum(r["success"] for r in records))
    finally:
        if server is not None:
            server.terminate()
            server.wait(timeout=30)
    policy = a.label or (str(a.checkpoint) if a.checkpoint else f"ws://{a.host}:{port}")
    write_results(a, records, policy, horizon)


def evaluate_scripted(a):
    """The scripted demonstrator on the evaluation's seeds (transfer_cube only)."""
    if a.task != "transfer_cube":
        sys.exit("the scripted demonstrator does transfer_cube only")
    from make_demos import scripted_episode

    ee, sim = aloha_sim.EndEffectorSim(), aloha_sim.JointSim(a.task)
    records = []
    for seed in range(a.first_seed, a.first_seed + a.episodes):
        states, _, _, first_success = scripted_episode(ee, sim, seed)
        records.append(
            {"seed": seed, "success": first_success is not None, "steps": (first_success or 299) + 1}
        )
    a.out.mkdir(parents=True, exist_ok=True)
    write_results(a, records, "scripted demonstrator (reads the cube's pose)", None)


def write_results(a, records, policy, horizon):
    successes = sum(r["success"] for r in records)
    low, high = wilson(successes, len(records))
    # A `vlia train` checkpoint is named after its step (step_0001000.safetensors).
    step = re.fullmatch(r"step_(\d+)", a.checkpoint.stem) if a.checkpoint is not None else None
    results = {
        "task": a.task,
        "policy": policy,
        "step": int(step.group(1)) if step else None,
        "episodes": len(records),
        "successes": successes,
        "success_rate": successes / len(records),
        "wilson_95": [low, high],
        "seeds": [a.first_seed, a.first_seed + a.episodes - 1],
        "replan": a.replan if horizon is not None else None,
        "action_horizon": horizon,
        "camera": {"name": "top", "sent_as": "cam_high", "height": a.height, "width": a.width},
        "max_episode_steps": aloha_sim.MAX_EPISODE_STEPS,
        "episodes_detail": records,
    }
    if all("max_reward" in r for r in records):
        # How far the episodes got: gym-aloha's reward levels (1 the right gripper touches
        # the cube, 2 lifts it, 3 the left touches it, 4 the left holds it in the air).
        results["episodes_reaching_reward"] = {
            str(level): sum(r["max_reward"] >= level for r in records) for level in range(1, aloha_sim.MAX_REWARD + 1)
        }
    partial = a.out / "results.partial.json"
    partial.write_text(json.dumps(results, indent=1) + "\n")
    os.replace(partial, a.out / "results.json")
    print(
        f"{a.task}: {successes}/{len(records)} successes ({100 * successes / len(records):.0f}%, "
        f"Wilson 95% {100 * low:.0f}-{100 * high:.0f}%) -> {a.out / 'results.json'}"
    )


if __name__ == "__main__":
    main()
