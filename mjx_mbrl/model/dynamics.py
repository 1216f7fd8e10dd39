"""The learned dynamics model under one name: its network (network.py), losses (losses.py) and
training (training.py)."""

from mjx_mbrl.model.losses import multi_step_loss, single_step_loss
from mjx_mbrl.model.network import (_ACT, MLP, Dynamics, MinitaurSpec, ModelParams, Normalizer, PlainSpec, build,
                                    carried_unsupported, open_loop, open_loop_error)
from mjx_mbrl.model.training import TrainState, fit_normalizer, init_train_state, make_optimizer, train

__all__ = ["MLP", "Dynamics", "MinitaurSpec", "ModelParams", "Normalizer", "PlainSpec", "TrainState", "_ACT", "build",
           "carried_unsupported", "fit_normalizer", "init_train_state", "make_optimizer", "multi_step_loss",
           "open_loop", "open_loop_error", "single_step_loss", "train"]
