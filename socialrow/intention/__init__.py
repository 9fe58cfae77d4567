"""Intention inference: which way will each vehicle go in the next 2 s — left, keep or right?

>>> from socialrow.intention import DatasetConfig, build_dataset, train, IntentionAttachment
>>> data = build_dataset(DatasetConfig(total_s=600))          # env traffic, 3 densities
>>> sta = train("sta", data.train, seed=0)                    # the S-TA model (paper §III-A)
>>> env.set_intention_model(IntentionAttachment(sta.model))   # fills the observations' SI_i

Modules: :mod:`~socialrow.intention.features` (the 3 × 3 region layout),
:mod:`~socialrow.intention.dataset` (windows, labels, split, Parquet),
:mod:`~socialrow.intention.recordings` (NGSIM US-101), :mod:`~socialrow.intention.sta` (S-TA),
:mod:`~socialrow.intention.baselines` (HMM-BF, HMM-AIO, LSTM-RNN, Bi-LSTM, SlowFast),
:mod:`~socialrow.intention.train`, :mod:`~socialrow.intention.evaluate` (Table III, Fig. 5, 7),
:mod:`~socialrow.intention.attach` (the env hook), :mod:`~socialrow.intention.cli`.
"""

from socialrow.intention.attach import IntentionAttachment
from socialrow.intention.baselines import LSTMRNN, BiLSTM, HMMClassifier, HMMConfig, SlowFast
from socialrow.intention.dataset import (
    DatasetConfig,
    DatasetError,
    Frames,
    IntentionDataset,
    WindowConfig,
    Windows,
    build_dataset,
    label_window,
    windows_from_frames,
)
from socialrow.intention.features import CLASSES, REGIONS, FeatureConfig, step_features
from socialrow.intention.recordings import build_recorded_dataset, read_ngsim_us101
from socialrow.intention.sta import STA, STAConfig, STAOutput
from socialrow.intention.train import (
    MODEL_KINDS,
    CheckpointError,
    Predictor,
    TrainConfig,
    load_checkpoint,
    save_checkpoint,
    train,
)

DEFAULT_CHECKPOINT = "sta_intention.pt"
"""File name of the shipped S-TA checkpoint in ``socialrow/checkpoints/``."""


def default_checkpoint_path() -> str:
    """Path of the shipped S-TA checkpoint (``socialrow/checkpoints/sta_intention.pt``)."""
    from pathlib import Path

    return str(Path(__file__).resolve().parents[1] / "checkpoints" / DEFAULT_CHECKPOINT)


__all__ = [
    "CLASSES",
    "DEFAULT_CHECKPOINT",
    "LSTMRNN",
    "MODEL_KINDS",
    "REGIONS",
    "STA",
    "BiLSTM",
    "CheckpointError",
    "DatasetConfig",
    "DatasetError",
    "FeatureConfig",
    "Frames",
    "HMMClassifier",
    "HMMConfig",
    "IntentionAttachment",
    "IntentionDataset",
    "Predictor",
    "STAConfig",
    "STAOutput",
    "SlowFast",
    "TrainConfig",
    "WindowConfig",
    "Windows",
    "build_dataset",
    "build_recorded_dataset",
    "default_checkpoint_path",
    "label_window",
    "load_checkpoint",
    "read_ngsim_us101",
    "save_checkpoint",
    "step_features",
    "train",
    "windows_from_frames",
]
