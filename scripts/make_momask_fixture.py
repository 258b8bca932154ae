#!/usr/bin/env python3
"""Writes tests/fixtures/momask_small.json: what MoMask's own modules compute on small,
fixed inputs, for tests/momask_golden_test.cpp to compare against this framework's.

    python3 scripts/make_momask_fixture.py MOMASK_CHECKOUT COMMIT

MOMASK_CHECKOUT is a copy of github.com/EricGuo5513/momask-codes at COMMIT (a clone, or
`git archive COMMIT` unpacked); its modules are imported from there, none are copied here.
Needs torch, einops, numpy and tqdm (Debian 13: python3-torch python3-einops python3-numpy
python3-tqdm). MoMask imports OpenAI's `clip` at module level; a stand-in module is
installed, as no text is encoded here. The suite reads only the JSON.

Recorded:
- rvq: MoMask's ResidualVQ (models/vq/residual_vq.py, QuantizeEMAReset layers) with given
  codebooks: the codes per layer and the quantised sum (evaluation mode), then one
  training forward (temperature 0: nearest codes, quantizer dropout off), which updates
  every layer's EMA codebook, and the gradient that forward passes to its input. The data
  is drawn so that every code of every layer is chosen at least twice (no dead code is
  reset, MoMask resets them at random) and no vector lies within 1e-3 of a tie.
- residual_transformer: MoMask's ResidualTransformer (models/mask_transformer/
  transformer.py, share_weight, the README's residual command): for given codes, lengths
  and drawn layers, the summed embeddings of the layers below (what its forward feeds
  trans_forward) and the logits its shared output projection makes of given states.
"""
import argparse
import json
import os
import subprocess
import sys
import types
from argparse import Namespace

import torch
from torch import nn

RVQ_LAYERS, RVQ_CODES, RVQ_DIM, RVQ_BATCH, RVQ_FRAMES, MU = 3, 8, 4, 2, 16, 0.99
RT_LAYERS, RT_CODES, RT_DIM, RT_BATCH, RT_TOKENS = 4, 10, 8, 3, 7


def install_clip_stand_in():
    """MoMask's transformer.py runs `import clip`; its constructor calls clip.load."""
    class NoText(nn.Module):
        def encode_text(self, tokens):
            raise RuntimeError("the fixture encodes no text")

    clip = types.ModuleType("clip")
    clip.load = lambda version, device="cpu", jit=False: (NoText(), None)
    clip.tokenize = lambda texts, truncate=True: torch.zeros(len(texts), 77, dtype=torch.long)
    sys.modules["clip"] = clip


def tolist(t):
    return t.detach().cpu().tolist()


def rvq_inputs(seed):
    """Codebooks of decreasing scale and vectors near sums of one code per layer."""
    g = torch.Generator().manual_seed(seed)
    books = torch.stack([torch.randn(RVQ_CODES, RVQ_DIM, generator=g) * s for s in (4.0, 1.0, 0.25)])
    vectors = RVQ_BATCH * RVQ_FRAMES
    # Each code twice, the rest at random: counts that differ from code to code.
    picks = [torch.cat([torch.arange(RVQ_CODES).repeat(2), torch.randint(RVQ_CODES, (vectors - 2 * RVQ_CODES,),
                                                                         generator=g)])[torch.randperm(vectors, generator=g)]
             for _ in range(RVQ_LAYERS)]
    x = sum(books[q][picks[q]] for q in range(RVQ_LAYERS)) + 0.05 * torch.randn(vectors, RVQ_DIM, generator=g)
    return books, x.view(RVQ_BATCH, RVQ_FRAMES, RVQ_DIM)


def well_separated(books, x):
    """Every code chosen twice or more per layer, every choice 1e-3 clear of the next."""
    residual = x.reshape(-1, RVQ_DIM)
    for book in books:
        distances = torch.cdist(residual, book) ** 2
        two = distances.topk(2, dim=1, largest=False).values
        codes = distances.argmin(1)
        if (two[:, 1] - two[:, 0]).min() < 1e-3 or torch.bincount(codes, minlength=RVQ_CODES).min() < 2:
            return False
        residual = residual - book[codes]
    return True


def rvq_fixture(momask_rvq):
    seed = next(s for s in range(1000) if well_separated(*rvq_inputs(s)))
    books, x = rvq_inputs(seed)
    rvq = momask_rvq.ResidualVQ(num_quantizers=RVQ_LAYERS, shared_codebook=False, quantize_dropout_prob=0.0,
                                quantize_dropout_cutoff_index=0, nb_code=RVQ_CODES, code_dim=RVQ_DIM,
                                args=Namespace(mu=MU))
    for layer, book in zip(rvq.layers, books):
        layer.init_codebook(book.clone())  # MoMask's own first-batch init: count 1, sum = code
    channels_first = x.permute(0, 2, 1).contiguous()  # MoMask's (N, code_dim, T)

    rvq.eval()
    codes = rvq.quantize(channels_first.clone())  # (N, T, Q)
    quantized = rvq.get_codebook_entry(codes)  # (N, code_dim, T)

    rvq.train()
    leaf = channels_first.clone().requires_grad_(True)
    outgoing = torch.randn(leaf.shape, generator=torch.Generator().manual_seed(seed + 1))
    # MoMask subtracts from its input in place; a copy keeps the leaf intact.
    trained_out, trained_codes, _, _ = rvq(leaf * 1.0, sample_codebook_temp=0.0)
    (trained_out * outgoing).sum().backward()
    assert torch.equal(trained_codes, codes), "a training forward at temperature 0 chose other codes"
    return {
        "num_quantizers": RVQ_LAYERS, "codebook_size": RVQ_CODES, "code_dim": RVQ_DIM, "ema_decay": MU,
        "seed": seed,
        "codebooks": tolist(books),
        "latents": tolist(x),                              # (N, T, d)
        "codes": tolist(codes.permute(0, 2, 1)),           # (N, Q, T)
        "quantized": tolist(quantized.permute(0, 2, 1)),   # (N, T, d)
        "codebooks_after_step": tolist(torch.stack([l.codebook for l in rvq.layers])),
        "ema_counts_after_step": tolist(torch.stack([l.code_count for l in rvq.layers])),
        "ema_sums_after_step": tolist(torch.stack([l.code_sum for l in rvq.layers])),
        "outgoing_gradient": tolist(outgoing.permute(0, 2, 1)),  # (N, T, d)
        "input_gradient": tolist(leaf.grad.permute(0, 2, 1)),    # (N, T, d)
    }


def residual_transformer_fixture(momask_transformer):
    torch.manual_seed(5)
    opt = Namespace(num_quantizers=RT_LAYERS, num_tokens=RT_CODES, device=torch.device("cpu"))
    model = momask_transformer.ResidualTransformer(
        code_dim=RT_DIM, cond_mode="text", latent_dim=16, ff_size=32, num_layers=1, num_heads=2, dropout=0.0,
        clip_dim=RT_DIM, shared_codebook=False, share_weight=True, clip_version="stand-in", opt=opt)
    lengths = torch.tensor([RT_TOKENS, 4, 6])
    codes = torch.randint(RT_CODES, (RT_BATCH, RT_TOKENS, RT_LAYERS))
    states = torch.randn(RT_BATCH, RT_DIM, RT_TOKENS)
    seen = {}

    def trans_forward(history_sum, qids, cond, padding_mask, force_mask=False):
        seen["summed"], seen["layers"] = history_sum.detach().clone(), qids.clone()
        return states

    def output_project(logits, qids):
        seen["logits"] = type(model).output_project(model, logits, qids).detach().clone()
        return seen["logits"]

    model.trans_forward, model.output_project = trans_forward, output_project
    model.encode_text = lambda texts: torch.zeros(len(texts), RT_DIM)
    model.forward(codes.clone(), ["a", "b", "c"], lengths)
    # After forward's process_embed_proj_weight: token_embed_weight (Q-1, K+1, d) embeds
    # layers 0..Q-2; output_proj_weight (Q-1, K+1, d) projects to layers 1..Q-1 and shares
    # rows 1..Q-2 with token_embed_weight. Row K is MoMask's padding token.
    return {
        "num_quantizers": RT_LAYERS, "codebook_size": RT_CODES, "width": RT_DIM,
        "token_embed_weight": tolist(model.token_embed_weight[:, :RT_CODES]),
        "output_proj_weight": tolist(model.output_proj_weight[:, :RT_CODES]),
        "codes": tolist(codes.permute(0, 2, 1)),             # (B, Q, L)
        "lengths": tolist(lengths),
        "layers": tolist(seen["layers"]),                     # (B,) in [1, Q)
        "summed": tolist(seen["summed"]),                     # (B, L, d)
        "states": tolist(states.permute(0, 2, 1)),            # (B, L, d)
        "logits": tolist(seen["logits"][:, :RT_CODES].permute(0, 2, 1)),  # (B, L, K)
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkout")
    parser.add_argument("commit")
    parser.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "tests", "fixtures",
                                                      "momask_small.json"))
    args = parser.parse_args()
    if os.path.isdir(os.path.join(args.checkout, ".git")):
        head = subprocess.run(["git", "-C", args.checkout, "rev-parse", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        if head != args.commit:
            sys.exit(f"{args.checkout} is at {head}, not {args.commit}")
    sys.path.insert(0, os.path.abspath(args.checkout))
    install_clip_stand_in()
    import models.vq.residual_vq as momask_rvq
    import models.mask_transformer.transformer as momask_transformer

    fixture = {
        "source": "github.com/EricGuo5513/momask-codes",
        "commit": args.commit,
        "torch": torch.__version__,
        "rvq": rvq_fixture(momask_rvq),
        "residual_transformer": residual_transformer_fixture(momask_transformer),
    }
    with open(args.out, "w") as f:
        json.dump(fixture, f)
        f.write("\n")


if __name__ == "__main__":
    main()
