"""The episode dataset: recording (crash-safe), recovery, checks, export, and loading for training.

Layout and guarantees: ``docs/dataset.md``. The API other code uses::

    load(root) -> Dataset                      # .fps .feature_names .units .groups .episodes
    select(ds, scenario=..., behaviour=...)    # -> Dataset with fewer episodes
    split(ds, train=9000, test=3000, by="scenario") -> (train_episodes, test_episodes)
    windows(array, length=50, stride=1)        # (T, F) -> (n, L, F)
    episode_windows(episodes, length=50)       # windows of many episodes, no boundary crossing
    MinMaxScaler                               # fit / transform / inverse_transform / state_dict
    write_dataset(root, episodes, feature_names, units, fps, labels, source=, groups=)
    DatasetWriter(root, fps=, quality=, ...).begin_episode(...) -> EpisodeRecorder.add/save
"""

from .check import Problem, check
from .errors import DatasetError, DatasetExistsError, DatasetFormatError, DatasetLockedError, DatasetMismatchError
from .loader import Dataset, Episode, MinMaxScaler, episode_windows, load, select, split, windows
from .recorder import DatasetWriter, EpisodeRecorder, write_dataset
from .recover import recover
from .schema import QualitySpec

__all__ = [
    "Dataset",
    "DatasetError",
    "DatasetExistsError",
    "DatasetFormatError",
    "DatasetLockedError",
    "DatasetMismatchError",
    "DatasetWriter",
    "Episode",
    "EpisodeRecorder",
    "MinMaxScaler",
    "Problem",
    "QualitySpec",
    "check",
    "episode_windows",
    "load",
    "recover",
    "select",
    "split",
    "windows",
    "write_dataset",
]
