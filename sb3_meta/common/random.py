"""A torch random generator that SB3 can save and restore like a module."""

from __future__ import annotations

from typing import Any

import torch as th


class TorchRNG:
    """
    Holds the ``torch.Generator`` of action noise and env-reset seeds, with ``state_dict`` /
    ``load_state_dict`` so that ``_get_torch_save_params`` saves it with the model.

    :param seed: initial seed; ``None`` draws one from the system
    """

    def __init__(self, seed: int | None = None) -> None:
        self.generator = th.Generator()
        if seed is None:
            self.generator.seed()
        else:
            self.generator.manual_seed(int(seed))

    def integers(self, high: int = 2**31 - 1) -> int:
        """:return: a random integer in ``[0, high)``, e.g. to seed env resets."""
        return int(th.randint(high, (1,), generator=self.generator).item())

    def state_dict(self) -> dict[str, Any]:
        return {"generator": self.generator.get_state()}

    def load_state_dict(self, state_dict: dict[str, Any], strict: bool = True) -> None:
        self.generator.set_state(state_dict["generator"].cpu())

    def __getstate__(self) -> dict[str, Any]:
        return self.state_dict()

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.generator = th.Generator()
        self.load_state_dict(state)
