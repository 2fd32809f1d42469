"""Builds the DINOv2 reference fixture for planner/tests/dinov2_reference.rs.

A small random DINOv2 (Hugging Face transformers' Dinov2Model, 5.27: hidden 64,
2 layers, 1 head, patch 14, 56 px) with randomised norms and layer scales is
exported in Meta's key layout; its outputs on two images, and PyTorch's
bicubic resize of a position grid with Meta's scale factors, are saved next
to it. Run: python3 make_dinov2_reference.py (needs torch, transformers,
safetensors). Not run by CI; the outputs are committed.
"""
import torch
from safetensors.torch import save_file
from transformers import Dinov2Config, Dinov2Model

torch.manual_seed(0)
cfg = Dinov2Config(hidden_size=64, num_hidden_layers=2, num_attention_heads=1, intermediate_size=256,
                   patch_size=14, image_size=56, layer_norm_eps=1e-6, hidden_act="gelu", layerscale_value=1.0)
model = Dinov2Model(cfg).eval()
with torch.no_grad():
    for name, p in model.named_parameters():
        if "norm" in name or "lambda1" in name or "bias" in name:
            p.add_(0.3 * torch.randn_like(p))
        if "position_embeddings" in name or "cls_token" in name:
            p.normal_(0, 0.5)
sd = model.state_dict()
meta = {
    "cls_token": sd["embeddings.cls_token"],
    "pos_embed": sd["embeddings.position_embeddings"],
    "patch_embed.proj.weight": sd["embeddings.patch_embeddings.projection.weight"],
    "patch_embed.proj.bias": sd["embeddings.patch_embeddings.projection.bias"],
    "norm.weight": sd["layernorm.weight"],
    "norm.bias": sd["layernorm.bias"],
}
for i in range(cfg.num_hidden_layers):
    p = f"encoder.layer.{i}."
    b = f"blocks.{i}."
    meta[b + "norm1.weight"] = sd[p + "norm1.weight"]
    meta[b + "norm1.bias"] = sd[p + "norm1.bias"]
    meta[b + "attn.qkv.weight"] = torch.cat([sd[p + f"attention.{k}_proj.weight"] for k in "qkv"])
    meta[b + "attn.qkv.bias"] = torch.cat([sd[p + f"attention.{k}_proj.bias"] for k in "qkv"])
    meta[b + "attn.proj.weight"] = sd[p + "attention.o_proj.weight"]
    meta[b + "attn.proj.bias"] = sd[p + "attention.o_proj.bias"]
    meta[b + "ls1.gamma"] = sd[p + "layer_scale1.lambda1"]
    meta[b + "norm2.weight"] = sd[p + "norm2.weight"]
    meta[b + "norm2.bias"] = sd[p + "norm2.bias"]
    meta[b + "mlp.fc1.weight"] = sd[p + "mlp.fc1.weight"]
    meta[b + "mlp.fc1.bias"] = sd[p + "mlp.fc1.bias"]
    meta[b + "mlp.fc2.weight"] = sd[p + "mlp.fc2.weight"]
    meta[b + "mlp.fc2.bias"] = sd[p + "mlp.fc2.bias"]
    meta[b + "ls2.gamma"] = sd[p + "layer_scale2.lambda1"]
save_file({k: v.contiguous() for k, v in meta.items()}, "dinov2_tiny_weights.safetensors")

g = torch.Generator().manual_seed(1)
images = torch.randint(0, 256, (2, 56, 56, 3), generator=g, dtype=torch.uint8)
mean = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
std = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
pixels = (images.permute(0, 3, 1, 2).float() / 255.0 - mean) / std
with torch.no_grad():
    tokens = model(pixel_values=pixels).last_hidden_state[:, 1:, :]

# Meta's interpolate_pos_encoding with interpolate_offset 0.1: scale factors, not sizes.
grid = meta["pos_embed"][:, 1:].reshape(1, 4, 4, 64).permute(0, 3, 1, 2)
resized = {}
for n in (3, 5, 16):
    s = (n + 0.1) / 4
    r = torch.nn.functional.interpolate(grid, scale_factor=(s, s), mode="bicubic", antialias=False)
    resized[f"pos_{n}"] = r.permute(0, 2, 3, 1).reshape(n * n, 64).contiguous()
save_file({"images": images.contiguous(), "tokens": tokens.contiguous(), **resized}, "dinov2_tiny_reference.safetensors")
print("tokens", tuple(tokens.shape), float(tokens.abs().mean()))
