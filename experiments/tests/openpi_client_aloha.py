"""Drives `vlia serve` of a three-camera ALOHA checkpoint with PyPI's openpi-client, with
the request a real ALOHA client sends: 480x640 CHW uint8 cameras under openpi's names.

Run by experiments/tests/real_robot_data.rs: python openpi_client_aloha.py PORT
"""

import sys

import numpy as np
from openpi_client import websocket_client_policy


def main():
    port = int(sys.argv[1])
    rng = np.random.default_rng(0)
    client = websocket_client_policy.WebsocketClientPolicy(host="127.0.0.1", port=port)
    meta = client.get_server_metadata()
    assert meta["image_keys"] == ["cam_high", "cam_left_wrist", "cam_right_wrist"], meta
    horizon = meta["action_horizon"]

    names = ["cam_high", "cam_low", "cam_left_wrist", "cam_right_wrist"]
    images = {c: rng.integers(0, 256, size=(3, 480, 640), dtype=np.uint8) for c in names}

    def request(cameras):
        return {
            "images": {c: images[c] for c in cameras},
            "state": np.linspace(-0.5, 0.5, 14).astype(np.float32),
            "prompt": "transfer the cube to the left arm",
        }

    # Every camera openpi's ALOHA clients send (cam_low is not one the model takes), then
    # a subset without the right wrist: both answered with [H, 14] finite actions.
    answers = []
    for cameras in (names, ["cam_high", "cam_left_wrist"], names):
        actions = client.infer(request(cameras))["actions"]
        assert actions.shape == (horizon, 14), actions.shape
        assert actions.dtype == np.float32 and np.all(np.isfinite(actions)), actions
        answers.append(actions)
    # The same request, the same answer; a missing wrist view changes it (its block is
    # masked, not filled with a black image the model would read).
    assert np.array_equal(answers[0], answers[2])
    assert not np.allclose(answers[0], answers[1])

    # Without the gaze camera the request is refused, naming it.
    try:
        client.infer(request(["cam_left_wrist", "cam_right_wrist"]))
        raise AssertionError("a request without the gaze camera was answered")
    except RuntimeError as e:
        assert "images/cam_high" in str(e), e
    print("openpi-client ALOHA check passed")


if __name__ == "__main__":
    main()
