#!/usr/bin/env python3
"""Writes tests/fixtures/t2m_finest_small.tar: a checkpoint laid out exactly as the
official text-to-motion evaluator's `finest.tar` (T2M's TextMotionMatchTrainer.save:
torch.save of the three state dicts, the three optimisers' state dicts, `epoch` and
`iter`), at small sizes; and t2m_finest_small.json: each tensor's shape, sum and first
value, which the C++ test compares after loading. The networks are T2M's
(networks/modules.py) with the same child names. Needs torch (Debian: python3-torch);
the test suite itself reads only the two files written here.

    /usr/bin/python3 scripts/make_t2m_fixture.py
"""
import json
import os

import torch
from torch import nn

# The sizes of tests/evaluator_test.cpp's small() options.
WORD, POS, MOVEMENT, TEXT_HIDDEN, MOTION_HIDDEN, EMBEDDING, POSE = 8, 15, 16, 12, 10, 6, 259


def output_net(inp, hidden, out):
    return nn.Sequential(nn.Linear(inp, hidden), nn.LayerNorm(hidden), nn.LeakyReLU(0.2, inplace=True),
                         nn.Linear(hidden, out))


class MovementConvEncoder(nn.Module):
    def __init__(self, input_size, hidden_size, output_size):
        super().__init__()
        self.main = nn.Sequential(
            nn.Conv1d(input_size, hidden_size, 4, 2, 1), nn.Dropout(0.2, inplace=True),
            nn.LeakyReLU(0.2, inplace=True),
            nn.Conv1d(hidden_size, output_size, 4, 2, 1), nn.Dropout(0.2, inplace=True),
            nn.LeakyReLU(0.2, inplace=True))
        self.out_net = nn.Linear(output_size, output_size)


class TextEncoderBiGRUCo(nn.Module):
    def __init__(self, word_size, pos_size, hidden_size, output_size):
        super().__init__()
        self.pos_emb = nn.Linear(pos_size, word_size)
        self.input_emb = nn.Linear(word_size, hidden_size)
        self.gru = nn.GRU(hidden_size, hidden_size, batch_first=True, bidirectional=True)
        self.output_net = output_net(hidden_size * 2, hidden_size, output_size)
        self.hidden = nn.Parameter(torch.randn((2, 1, hidden_size), requires_grad=True))


class MotionEncoderBiGRUCo(nn.Module):
    def __init__(self, input_size, hidden_size, output_size):
        super().__init__()
        self.input_emb = nn.Linear(input_size, hidden_size)
        self.gru = nn.GRU(hidden_size, hidden_size, batch_first=True, bidirectional=True)
        self.output_net = output_net(hidden_size * 2, hidden_size, output_size)
        self.hidden = nn.Parameter(torch.randn((2, 1, hidden_size), requires_grad=True))


def main():
    torch.manual_seed(2022)
    nets = {
        "text_encoder": TextEncoderBiGRUCo(WORD, POS, TEXT_HIDDEN, EMBEDDING),
        "motion_encoder": MotionEncoderBiGRUCo(MOVEMENT, MOTION_HIDDEN, EMBEDDING),
        "movement_encoder": MovementConvEncoder(POSE, MOVEMENT, MOVEMENT),
    }
    state = {}
    for name, net in nets.items():
        optimizer = torch.optim.Adam(net.parameters(), lr=1e-4)
        sum(p.sum() for p in net.parameters()).backward()
        optimizer.step()  # the optimiser state then holds tensors too, as in a real run
        state[name] = net.state_dict()
        assert hasattr(state[name], "_metadata"), "a state dict carries _metadata"
        state["opt_" + name] = optimizer.state_dict()
    state["epoch"] = 49
    state["iter"] = 120345

    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "fixtures")
    os.makedirs(here, exist_ok=True)
    torch.save(state, os.path.join(here, "t2m_finest_small.tar"))
    expected = {f"{name}.{key}": {"shape": list(t.shape), "sum": float(t.double().sum()),
                                  "first": float(t.flatten()[0])}
                for name in nets for key, t in state[name].items()}
    with open(os.path.join(here, "t2m_finest_small.json"), "w") as f:
        json.dump(expected, f, indent=1, sort_keys=True)
        f.write("\n")


if __name__ == "__main__":
    main()
