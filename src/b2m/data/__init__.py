"""Datasets: robomimic-layout HDF5 files, their validation, and their collection."""

from b2m.data.dataset import Dataset, DatasetError, DatasetWriter, Episode, open_dataset

__all__ = ["Dataset", "DatasetError", "DatasetWriter", "Episode", "open_dataset"]
