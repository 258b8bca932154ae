#!/usr/bin/env python3
"""Writes tests/fixtures/clip_text_small.pt: a TorchScript archive made the way OpenAI's
CLIP archives are (torch.jit.trace of CLIP's model code, weights in float16), at small
sizes; and clip_text_small.json: token ids and the pooled text features that CLIP's own
encode_text gives for them (in float32, from the float16 weights). The module code is
CLIP's (clip/model.py: LayerNorm, QuickGELU, ResidualAttentionBlock, Transformer,
encode_text) with its child names, plus a stand-in image tower that loaders ignore.
Needs torch (Debian: python3-torch); the test suite reads only the two files.

    /usr/bin/python3 scripts/make_clip_fixture.py
"""
import json
import os
from collections import OrderedDict

import torch
from torch import nn

VOCAB, CONTEXT, WIDTH, LAYERS, EMBED = 320, 16, 64, 2, 32  # heads = WIDTH // 64, as CLIP's build_model


class LayerNorm(nn.LayerNorm):
    def forward(self, x):
        return super().forward(x.type(torch.float32)).type(x.dtype)


class QuickGELU(nn.Module):
    def forward(self, x):
        return x * torch.sigmoid(1.702 * x)


class ResidualAttentionBlock(nn.Module):
    def __init__(self, d_model, n_head, attn_mask):
        super().__init__()
        self.attn = nn.MultiheadAttention(d_model, n_head)
        self.ln_1 = LayerNorm(d_model)
        self.mlp = nn.Sequential(OrderedDict([("c_fc", nn.Linear(d_model, d_model * 4)), ("gelu", QuickGELU()),
                                              ("c_proj", nn.Linear(d_model * 4, d_model))]))
        self.ln_2 = LayerNorm(d_model)
        self.attn_mask = attn_mask

    def attention(self, x):
        mask = self.attn_mask.to(dtype=x.dtype, device=x.device)
        return self.attn(x, x, x, need_weights=False, attn_mask=mask)[0]

    def forward(self, x):
        x = x + self.attention(self.ln_1(x))
        return x + self.mlp(self.ln_2(x))


class Transformer(nn.Module):
    def __init__(self, width, layers, heads, attn_mask):
        super().__init__()
        self.resblocks = nn.Sequential(*[ResidualAttentionBlock(width, heads, attn_mask) for _ in range(layers)])

    def forward(self, x):
        return self.resblocks(x)


class TinyClip(nn.Module):
    def __init__(self):
        super().__init__()
        mask = torch.empty(CONTEXT, CONTEXT).fill_(float("-inf")).triu_(1)
        self.visual = nn.Conv2d(3, 8, 4)  # stands in for the image tower
        self.transformer = Transformer(WIDTH, LAYERS, WIDTH // 64, mask)
        self.token_embedding = nn.Embedding(VOCAB, WIDTH)
        self.positional_embedding = nn.Parameter(torch.randn(CONTEXT, WIDTH) * 0.01)
        self.ln_final = LayerNorm(WIDTH)
        self.text_projection = nn.Parameter(torch.randn(WIDTH, EMBED) * WIDTH ** -0.5)
        self.logit_scale = nn.Parameter(torch.ones([]))

    def forward(self, text):  # CLIP's encode_text
        x = self.token_embedding(text) + self.positional_embedding
        x = self.transformer(x.permute(1, 0, 2)).permute(1, 0, 2)
        x = self.ln_final(x)
        return x[torch.arange(x.shape[0]), text.argmax(dim=-1)] @ self.text_projection


def main():
    torch.manual_seed(2021)
    model = TinyClip().eval()
    for p in model.parameters():  # non-trivial norms and biases, so a swapped tensor shows
        with torch.no_grad():
            if p.dim() == 1:
                p.add_(torch.randn_like(p) * 0.1)
    model = model.half().float()  # the archive holds float16: compute with the rounded weights
    end = VOCAB - 1  # CLIP's end token is the largest id: argmax finds it
    rows = [[VOCAB - 2, 5, 17, 200, end], [VOCAB - 2, 42, end], [VOCAB - 2] + list(range(100, 112)) + [end]]
    ids = torch.zeros(len(rows), CONTEXT, dtype=torch.long)
    for i, r in enumerate(rows):
        ids[i, :len(r)] = torch.tensor(r)
    with torch.no_grad():
        pooled = model(ids)
        traced = torch.jit.trace(model, ids)
    traced = traced.half()
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "fixtures")
    os.makedirs(here, exist_ok=True)
    traced.save(os.path.join(here, "clip_text_small.pt"))
    with open(os.path.join(here, "clip_text_small.json"), "w") as f:
        json.dump({"ids": rows, "pooled": pooled.tolist()}, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
