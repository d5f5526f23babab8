"""Type aliases shared by the algorithm and its maths."""

from __future__ import annotations

import torch as th

#: A policy's parameters by name, as ``nn.Module.named_parameters`` gives them (with a leading task axis where batched).
Params = dict[str, th.Tensor]
