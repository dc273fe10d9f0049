"""Modules a streaming step cannot compute, one construct each: the converter must refuse every one by name."""

import torch
from torch import nn
from torch.nn import functional as F


class _Net(nn.Module):
    def head(self, x):  # [B, C, T] → [B, T, 3]
        return x[:, :3].transpose(1, 2)


class LookAheadPad(_Net):
    def __init__(self):
        super().__init__()
        self.conv = nn.Conv1d(6, 8, 3)

    def forward(self, imu):
        return self.head(self.conv(F.pad(imu.transpose(1, 2), (1, 1))))


class SymmetricPadding(_Net):
    def __init__(self):
        super().__init__()
        self.conv = nn.Conv1d(6, 8, 5, padding=2)

    def forward(self, imu):
        return self.head(self.conv(imu.transpose(1, 2)))


class Bidirectional(nn.Module):
    def __init__(self):
        super().__init__()
        self.lstm = nn.LSTM(6, 4, batch_first=True, bidirectional=True)

    def forward(self, imu):
        return self.lstm(imu)[0][..., :3]


class GroupNormOverTime(_Net):
    def __init__(self):
        super().__init__()
        self.conv = nn.Conv1d(6, 8, 1)
        self.norm = nn.GroupNorm(2, 8)

    def forward(self, imu):
        return self.head(self.norm(self.conv(imu.transpose(1, 2))))


class InstanceNormOverTime(_Net):
    def __init__(self):
        super().__init__()
        self.norm = nn.InstanceNorm1d(6)

    def forward(self, imu):
        return self.head(self.norm(imu.transpose(1, 2)))


class PoolingOverTime(_Net):
    def __init__(self):
        super().__init__()
        self.pool = nn.AvgPool1d(3, stride=1, padding=1)

    def forward(self, imu):
        return self.head(self.pool(imu.transpose(1, 2)))


class AttentionWithoutMask(nn.Module):
    def __init__(self):
        super().__init__()
        self.attention = nn.MultiheadAttention(6, 2, batch_first=True)

    def forward(self, imu):
        return self.attention(imu, imu, imu, need_weights=False)[0][..., :3]


class StridedConv(_Net):
    def __init__(self):
        super().__init__()
        self.conv = nn.Conv1d(6, 8, 2, stride=2)

    def forward(self, imu):
        x = self.conv(F.pad(imu.transpose(1, 2), (1, 0)))
        return self.head(torch.repeat_interleave(x, 2, dim=2))


class UnknownModule(nn.Module):
    def __init__(self):
        super().__init__()
        self.rnn = nn.RNN(6, 3, batch_first=True)

    def forward(self, imu):
        return self.rnn(imu)[0]


REFUSED = {  # class → (the layer path its refusal names, a word of the reason)
    "LookAheadPad": ("conv", "ahead"),
    "SymmetricPadding": ("conv", "ahead"),
    "Bidirectional": ("lstm", "bidirectional"),
    "GroupNormOverTime": ("norm", "frame axis"),
    "InstanceNormOverTime": ("norm", "frame axis"),
    "PoolingOverTime": ("pool", "pools over frames"),
    "AttentionWithoutMask": ("attention", "causal mask"),
    "StridedConv": ("conv", "stride"),
    "UnknownModule": ("rnn", "RNN is not a layer"),
}
