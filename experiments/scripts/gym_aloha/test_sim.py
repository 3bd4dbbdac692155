"""Checks that aloha_sim's render-free simulation is gym-aloha's own, step for step.

For a few seeds and random actions, `JointSim` and gym-aloha's registered
`gym_aloha/AlohaTransferCube-v0` / `AlohaInsertion-v0` environments must report the same
14-D state (exactly) and the same reward at every step, and the `top` image must be the
one gym-aloha returns. Also checks that bad actions are refused by name.

    ~/.cache/vlia-venvs/gym-aloha/bin/python experiments/scripts/gym_aloha/test_sim.py
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import aloha_sim  # noqa: E402

SCRIPTED_SEED = 4


def main():
    import gymnasium as gym
    import gym_aloha  # noqa: F401  (registers the environments)

    for task, env_id in (("transfer_cube", "AlohaTransferCube-v0"), ("insertion", "AlohaInsertion-v0")):
        reference = gym.make(f"gym_aloha/{env_id}", obs_type="pixels_agent_pos")
        sim = aloha_sim.JointSim(task)
        for seed in (0, 7):
            obs, _ = reference.reset(seed=seed)
            state = sim.reset(seed)
            assert np.array_equal(obs["agent_pos"], state), (task, seed, obs["agent_pos"], state)
            assert np.array_equal(obs["pixels"]["top"], sim.render(480, 640)), (task, seed, "top image")
            rng = np.random.default_rng(seed)
            # Small moves around the start pose keep the arms in range and touch nothing
            # at first; the grippers open and close.
            start = np.array(aloha_sim.constants.START_ARM_POSE[:6] * 2)
            for step in range(12):
                action = np.zeros(14)
                action[[0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12]] = start + rng.uniform(-0.3, 0.3, 12)
                action[[6, 13]] = rng.uniform(0, 1, 2)
                obs, reward, terminated, _, _ = reference.step(action)
                state, sim_reward = sim.step(action)
                assert np.array_equal(obs["agent_pos"], state), (task, seed, step, obs["agent_pos"] - state)
                assert reward == sim_reward, (task, seed, step, reward, sim_reward)
                assert terminated == (sim_reward == aloha_sim.MAX_REWARD)
        print(f"{task}: states and rewards equal gym-aloha's over 2 seeds x 12 steps, images equal at reset")

    # A whole scripted transfer, until gym-aloha calls it done: the rewards go through
    # touch, lift, the left gripper's touch and the transfer, the same step in both.
    from make_demos import scripted_episode

    sim = aloha_sim.JointSim("transfer_cube")
    _, actions, _, first_success = scripted_episode(aloha_sim.EndEffectorSim(), sim, SCRIPTED_SEED)
    assert first_success is not None, f"the scripted transfer of seed {SCRIPTED_SEED} failed"
    reference = gym.make("gym_aloha/AlohaTransferCube-v0", obs_type="pixels_agent_pos")
    obs, _ = reference.reset(seed=SCRIPTED_SEED)
    rewards = []
    for step, action in enumerate(actions):
        obs, reward, terminated, _, _ = reference.step(action)
        rewards.append(reward)
        if terminated:
            break
    assert step == first_success, (step, first_success)
    assert {1, 2, 4} <= set(rewards), sorted(set(rewards))
    print(f"transfer_cube: the scripted episode of seed {SCRIPTED_SEED} succeeds at step {step} in gym-aloha too")

    sim.reset(0)
    for bad in (np.zeros(13), np.full(14, np.nan)):
        try:
            sim.step(bad)
            raise AssertionError(f"the action {bad} was taken")
        except ValueError as e:
            assert "14 finite numbers" in str(e), e
    try:
        aloha_sim.JointSim("stack_cups")
        raise AssertionError("an unknown task was built")
    except ValueError as e:
        assert "stack_cups" in str(e) and "transfer_cube" in str(e), e
    print("bad actions and an unknown task refused by name")


if __name__ == "__main__":
    main()
