"""Data preprocessing for energy prediction: cleaning, feature selection, sequence packaging.

The paper's three preprocessing tasks, in order, are cleaning each flight segment onto the
100 ms grid, selecting and normalising features (fitted on training flights only), and
packaging windows of ``len_in`` inputs and up to ``len_pred`` vbat targets. Flights are
split whole: no flight has segments on both sides of a train/test split.

The logs themselves are read by :mod:`epds.core.logs` (Parquet/CSV columns, Crazyflie log
names mapped to the schema). Modules, each importing only those listed above it:

- :mod:`~epds.ecp.data.encoders`: the encoded features, each a function of a Segment's columns;
- :mod:`~epds.ecp.data.config`: :class:`EcpConfig` and :func:`load_config` (``configs/ecp.toml``);
- :mod:`~epds.ecp.data.cleaning`: :class:`Segment`, :func:`clean_segment`, prediction windows;
- :mod:`~epds.ecp.data.features`: :class:`FeaturePipeline`, normalisation and PCA;
- :mod:`~epds.ecp.data.datasets`: :class:`Dataset`, :func:`load_dataset`, :func:`load_logs`,
  checksums and flight fingerprints;
- :mod:`~epds.ecp.data.sequences`: window positions and :class:`TrainingArrays`;
- :mod:`~epds.ecp.data.splits`: :class:`Split`, train/validation/test splits and k folds.
"""

from epds.ecp.data.cleaning import Segment, clean_segment, segment_from_history
from epds.ecp.data.config import DEFAULT_CONFIG, MODEL_KINDS, EcpConfig, load_config
from epds.ecp.data.datasets import (
    Dataset,
    data_checksum,
    flight_fingerprints,
    load_dataset,
    load_logs,
)
from epds.ecp.data.features import FeaturePipeline
from epds.ecp.data.sequences import (
    TrainingArrays,
    require_windows,
    training_arrays,
    window_positions,
)
from epds.ecp.data.splits import Split, kfold_flights, split_flights, split_train_val

__all__ = [
    "DEFAULT_CONFIG", "MODEL_KINDS", "Dataset", "EcpConfig", "FeaturePipeline", "Segment", "Split",
    "TrainingArrays", "clean_segment", "data_checksum", "flight_fingerprints", "kfold_flights",
    "load_config", "load_dataset", "load_logs", "require_windows",
    "segment_from_history", "split_flights", "split_train_val", "training_arrays", "window_positions",
]
