"""Writes a PaliGemma-3B-224 checkpoint of random weights in the layout Google publishes
(config.json, model.safetensors.index.json and three bf16 shards, by transformers'
save_pretrained), plus inputs for `vlia hf-logits`: for measuring load time, peak memory
and a forward pass at real size without downloading the real weights.

    python vlia-backbones/tools/make_random_paligemma_3b.py OUT_DIR

Needs PyTorch and transformers (not the Rust build or CI); ~6 GB of memory and disk.
"""

import os
import sys

import torch
from safetensors.torch import save_file
from transformers import PaliGemmaConfig, PaliGemmaForConditionalGeneration

IMAGE_TOKEN = 257152


def main(out):
    torch.manual_seed(0)
    # google/paligemma-3b-pt-224's sizes: SigLIP So400m/14 at 224 px and Gemma-2B.
    config = PaliGemmaConfig(
        vision_config=dict(
            hidden_size=1152,
            intermediate_size=4304,
            num_hidden_layers=27,
            num_attention_heads=16,
            image_size=224,
            patch_size=14,
            layer_norm_eps=1e-6,
            hidden_act="gelu_pytorch_tanh",
            vision_use_head=False,
        ),
        text_config=dict(
            model_type="gemma",
            hidden_size=2048,
            intermediate_size=16384,
            num_hidden_layers=18,
            num_attention_heads=8,
            num_key_value_heads=1,
            head_dim=256,
            vocab_size=257216,
            rms_norm_eps=1e-6,
            rope_theta=10000.0,
            hidden_activation="gelu_pytorch_tanh",
        ),
        image_token_index=IMAGE_TOKEN,
        projection_dim=2048,
        vocab_size=257216,
    )
    torch.set_default_dtype(torch.bfloat16)
    model = PaliGemmaForConditionalGeneration(config).eval()
    print("parameters", sum(p.numel() for p in model.parameters()))
    model.save_pretrained(out, safe_serialization=True, max_shard_size="2GB")
    # One 224x224 image (256 image tokens), then <bos>, a few text ids and "\n" (108).
    pixel_values = torch.rand(1, 3, 224, 224, dtype=torch.float32) * 2 - 1
    text = torch.randint(1000, 200000, (1, 8))
    input_ids = torch.cat(
        [torch.full((1, 256), IMAGE_TOKEN), torch.tensor([[2]]), text, torch.tensor([[108]])], dim=1
    )
    save_file({"pixel_values": pixel_values, "input_ids": input_ids.contiguous()}, os.path.join(out, "inputs.safetensors"))
    print("written to", out, sorted(os.listdir(out)))


if __name__ == "__main__":
    main(sys.argv[1])
