"""Reference timings for ``mimetic bench diffusion``: LeRobot's Diffusion Policy U-Net
(``DiffusionConditionalUnet1d`` of lerobot 0.3.2) sampled with diffusers' schedulers.

lerobot does not install beside mimetic (its package import needs torchvision, which does not
import beside torch 2.13.0 here), so this script loads the one module it needs from lerobot's
source file, with stand-ins for the lerobot modules and torchvision that the U-Net does not
use. Set up a virtual environment once::

    python -m venv /tmp/lerobot-ref
    /tmp/lerobot-ref/bin/pip install torch==2.13.0 diffusers==0.43.0 einops numpy
    /tmp/lerobot-ref/bin/pip install --no-deps lerobot==0.3.2
    mimetic bench diffusion --reference-python /tmp/lerobot-ref/bin/python

Reads one JSON object on stdin (``sizes``: a list of ``{"down_dims", "step_embed"}``,
``action_dim``, ``condition_dim``, ``horizon``, ``train_batch``, ``repeats``) and prints one
JSON object: per size, parameters, milliseconds per forward pass and per action chunk with
DDIM-10 and DDPM-100 (batch 1), and training samples per second; all on one torch thread.
Imports nothing from mimetic.
"""

from __future__ import annotations

import importlib.util
import json
import sys
import time
import types
from pathlib import Path
from typing import Any

import torch
from torch import nn


def load_unet() -> Any:
    spec = importlib.util.find_spec("lerobot")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("diffusion_reference: lerobot==0.3.2 is not installed here "
                         "(pip install --no-deps lerobot==0.3.2)")
    source = Path(next(iter(spec.submodule_search_locations))) / "policies" / "diffusion" / \
        "modeling_diffusion.py"
    stand_ins: dict[str, dict[str, Any]] = {
        "torchvision": {},
        "lerobot": {}, "lerobot.policies": {}, "lerobot.policies.diffusion": {},
        "lerobot.constants": {"ACTION": "action", "OBS_ENV_STATE": "observation.environment_state",
                              "OBS_IMAGES": "observation.images", "OBS_STATE": "observation.state"},
        "lerobot.policies.diffusion.configuration_diffusion": {"DiffusionConfig": object},
        "lerobot.policies.normalize": {"Normalize": nn.Module, "Unnormalize": nn.Module},
        "lerobot.policies.pretrained": {"PreTrainedPolicy": nn.Module},
        "lerobot.policies.utils": {name: None for name in (
            "get_device_from_parameters", "get_dtype_from_parameters", "get_output_shape",
            "populate_queues")},
    }
    for name, attributes in stand_ins.items():
        module = types.ModuleType(name)
        module.__dict__.update(attributes)
        sys.modules.setdefault(name, module)
    module_spec = importlib.util.spec_from_file_location("lerobot_modeling_diffusion", source)
    assert module_spec is not None and module_spec.loader is not None
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    return module.DiffusionConditionalUnet1d


def median_ms(function: Any, repeats: int) -> float:
    function()  # warm up
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        function()
        times.append(time.perf_counter() - began)
    return 1e3 * sorted(times)[len(times) // 2]


def time_size(unet_class: Any, size: dict[str, Any], request: dict[str, Any]
              ) -> dict[str, Any]:
    """Parameters, forward, chunk and training figures of one U-Net size."""
    from diffusers import DDIMScheduler, DDPMScheduler

    action_dim, condition_dim = request["action_dim"], request["condition_dim"]
    horizon, repeats = request["horizon"], request["repeats"]
    config = types.SimpleNamespace(
        diffusion_step_embed_dim=size["step_embed"], down_dims=tuple(size["down_dims"]),
        kernel_size=5, n_groups=8, use_film_scale_modulation=True,
        action_feature=types.SimpleNamespace(shape=(action_dim,)))
    torch.manual_seed(0)
    unet = unet_class(config, global_cond_dim=condition_dim).eval()
    condition = torch.randn(1, condition_dim)
    sample = torch.randn(1, horizon, action_dim)

    def chunk(scheduler: Any, steps: int) -> torch.Tensor:
        with torch.inference_mode():
            scheduler.set_timesteps(steps)
            x = torch.randn(1, horizon, action_dim)
            for t in scheduler.timesteps:
                x = scheduler.step(unet(x, torch.full((1,), t, dtype=torch.long),
                                        global_cond=condition), t, x).prev_sample
            return x

    def forward() -> None:
        with torch.inference_mode():
            unet(sample, torch.full((1,), 50, dtype=torch.long), global_cond=condition)

    row = {"down_dims": list(config.down_dims), "step_embed": config.diffusion_step_embed_dim,
           "parameters": sum(p.numel() for p in unet.parameters()),
           "forward_ms": median_ms(forward, repeats)}
    for name, kind, steps in (("ddim10", DDIMScheduler, 10), ("ddpm100", DDPMScheduler, 100)):
        scheduler = kind(num_train_timesteps=100, beta_schedule="squaredcos_cap_v2",
                         clip_sample=True, prediction_type="epsilon")
        row[f"{name}_ms"] = median_ms(lambda s=scheduler, n=steps: chunk(s, n),
                                      max(3, repeats // (4 if steps > 10 else 1)))
    unet.train()
    optimizer = torch.optim.AdamW(unet.parameters(), lr=1e-4)
    batch = request["train_batch"]
    actions = torch.randn(batch, horizon, action_dim)
    conditions = torch.randn(batch, condition_dim)

    def train_step() -> None:
        steps = torch.randint(0, 100, (batch,))
        noise = torch.randn_like(actions)
        loss = nn.functional.mse_loss(unet(actions + noise, steps, global_cond=conditions),
                                      noise)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    row["train_samples_per_second"] = batch / (median_ms(train_step, max(3, repeats // 4))
                                               / 1e3)
    return row


def main() -> None:
    import diffusers  # noqa: F401  (before the stand-ins: diffusers looks for torchvision)

    torch.set_num_threads(1)
    request = json.load(sys.stdin)
    unet_class = load_unet()
    results = [time_size(unet_class, size, request) for size in request["sizes"]]
    print(json.dumps({"results": results, "torch": torch.__version__,
                      "threads": torch.get_num_threads()}))


if __name__ == "__main__":
    main()
