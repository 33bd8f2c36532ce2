#!/usr/bin/env python3
"""Loads .pthw files with PyTorch itself, as the reference's utils.load_weight does
(torch.load, then load_state_dict into an R2D2Net-shaped module, strictly), and checks that
each equals its original tensor for tensor, bit for bit.

  torch_load_check.py EXPORTED.pthw ORIGINAL.pthw [EXPORTED ORIGINAL ...]

The module is built from the reference's state-dict layout (shared/reference/sad_agents/README.md,
section 2): net (Linear, ReLU[, Linear, ReLU]), lstm, fc_v, fc_a, pred.
"""
import collections
import sys

import torch
from torch import nn


class ReferenceShapedNet(nn.Module):
    def __init__(self, in_dim, hid_dim, out_dim, lstm_layers, fc_layers, pred_dim):
        super().__init__()
        layers = [nn.Linear(in_dim, hid_dim), nn.ReLU()]
        for _ in range(1, fc_layers):
            layers += [nn.Linear(hid_dim, hid_dim), nn.ReLU()]
        self.net = nn.Sequential(*layers)
        self.lstm = nn.LSTM(hid_dim, hid_dim, num_layers=lstm_layers)
        self.fc_v = nn.Linear(hid_dim, 1)
        self.fc_a = nn.Linear(hid_dim, out_dim)
        self.pred = nn.Linear(hid_dim, pred_dim)


def check(exported, original):
    state = torch.load(exported, map_location="cpu")
    if not isinstance(state, collections.OrderedDict) or not hasattr(state, "_metadata"):
        sys.exit(f"FAIL {exported}: not an OrderedDict with _metadata, as state_dict() gives")
    net = ReferenceShapedNet(
        state["net.0.weight"].size(1), state["fc_a.weight"].size(1), state["fc_a.weight"].size(0),
        sum(k.startswith("lstm.weight_ih_l") for k in state),
        sum(k.startswith("net.") and k.endswith(".weight") for k in state),
        state["pred.weight"].size(0))
    net.load_state_dict(state)  # strict: every key of the module, nothing else
    reference = torch.load(original, map_location="cpu")
    if list(state.keys()) != list(reference.keys()):
        sys.exit(f"FAIL {exported}: keys {list(state.keys())} != {list(reference.keys())}")
    for key, tensor in reference.items():
        if tensor.dtype != state[key].dtype or not torch.equal(tensor, state[key]):
            sys.exit(f"FAIL {exported}: tensor {key} differs from {original}")
    print(f"ok {exported}: {len(state)} tensors load into the reference's layout and equal {original}")


if __name__ == "__main__":
    args = sys.argv[1:]
    if not args or len(args) % 2:
        sys.exit(__doc__)
    for i in range(0, len(args), 2):
        check(args[i], args[i + 1])
