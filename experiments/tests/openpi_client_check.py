"""Drives `vlia serve` with PyPI's openpi-client, as a robot would.

Run by experiments/tests/serve.rs: python openpi_client_check.py PORT
"""

import sys

import numpy as np
from openpi_client import websocket_client_policy


def aloha_observation(rng):
    # openpi's ALOHA clients send four CHW uint8 cameras at 224x224; VLIA's model sees
    # only the head camera, letterboxed to its own input size.
    cams = ["cam_high", "cam_low", "cam_left_wrist", "cam_right_wrist"]
    return {
        "images": {c: rng.integers(0, 256, size=(3, 224, 224), dtype=np.uint8) for c in cams},
        "state": np.zeros(14, dtype=np.float32),
        "prompt": "put the red cube on the plate",
    }


def main():
    port = int(sys.argv[1])
    rng = np.random.default_rng(0)
    client = websocket_client_policy.WebsocketClientPolicy(host="127.0.0.1", port=port)

    meta = client.get_server_metadata()
    assert meta["server"] == "vlia serve", meta
    assert meta["default_embodiment"] == "aloha", meta
    assert meta["image_keys"] == ["cam_high"], meta
    aloha = [e for e in meta["embodiments"] if e["name"] == "aloha"][0]
    horizon = meta["action_horizon"]

    obs = aloha_observation(rng)
    reply = client.infer(obs)
    actions = reply["actions"]
    assert actions.dtype == np.float32, actions.dtype
    assert actions.shape == (horizon, aloha["action_dim"]) == (horizon, 14), actions.shape
    assert np.all(np.isfinite(actions))
    # Native ALOHA units: joint angles in radians and grippers in [0, 1] stay small.
    assert np.all(np.abs(actions) < 10.0), actions
    assert "infer_ms" in reply["server_timing"]
    predicted = reply["gaze"]["point"]
    assert predicted.shape == (2,) and not reply["gaze"]["given"]

    # The noise restarts for every request: the same observation, the same answer.
    assert np.array_equal(client.infer(obs)["actions"], actions)
    # Steering: the given pixel (of the 224x224 request image) is what the expert acts on.
    answers = []
    for target in ([30.0, 40.0], [190.0, 180.0]):
        steered = dict(obs, gaze=np.array(target, dtype=np.float32))
        r = client.infer(steered)
        assert r["gaze"]["given"], r["gaze"]
        assert np.allclose(r["gaze"]["point"], target, atol=224 / 32), (r["gaze"], target)
        answers.append(r["actions"])
    assert not np.allclose(answers[0], answers[1]), "steering did not change the answer"

    # A malformed frame is refused with a text frame and close code 1011 ...
    bad = websocket_client_policy.WebsocketClientPolicy(host="127.0.0.1", port=port)
    bad._ws.send(b"\x85\xa5state")  # a map of 5 cut after its first key
    refusal = bad._ws.recv()
    assert isinstance(refusal, str) and "not valid msgpack" in refusal, refusal
    try:
        bad._ws.recv()
        raise AssertionError("the server kept a refused connection open")
    except Exception as e:  # websockets raises ConnectionClosedError with the code
        assert "1011" in str(e), e
    # ... and so is a request missing its state, through the client's own infer().
    try:
        client2 = websocket_client_policy.WebsocketClientPolicy(host="127.0.0.1", port=port)
        client2.infer({k: v for k, v in obs.items() if k != "state"})
        raise AssertionError("a request without `state` was answered")
    except RuntimeError as e:
        assert "missing key `state`" in str(e), e

    # The first client is still served.
    again = client.infer(obs)
    assert again["actions"].shape == (horizon, 14)
    print("openpi-client check passed")


if __name__ == "__main__":
    main()
