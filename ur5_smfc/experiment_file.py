"""Reading experiment files (``config/experiments/*.yaml``) into a validated configuration.

The file is a YAML mapping in the format of :mod:`ur5_smfc.core.experiment`. Every error
(unreadable file, YAML syntax, unknown section or key, value out of range) is a
:class:`~ur5_smfc.core.errors.ConfigurationError` whose message names the file and the key,
raised before anything starts.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from ur5_smfc.core.errors import ConfigurationError
from ur5_smfc.core.experiment import ExperimentConfig, experiment_from_dict

__all__ = ["load_experiment", "ExperimentFileError"]


class ExperimentFileError(ConfigurationError):
    """A configuration error located in an experiment file."""

    def __init__(self, path: Path, key: str, value: object, allowed: str) -> None:
        """Record the file along with the key, value and what is allowed."""
        self.path = Path(path)
        super().__init__(key, value, allowed)
        self.args = (f"{self.path}: {self.args[0]}",)


def load_experiment(path: str | Path) -> ExperimentConfig:
    """Read and validate the experiment file ``path``.

    Raises:
        ExperimentFileError: naming the file and the offending key.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ExperimentFileError(path, "file", str(path), f"a readable experiment file ({exc.strerror})") from exc
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ExperimentFileError(path, "yaml", str(exc).splitlines()[0], "valid YAML") from exc
    if raw is None:
        raw = {}
    try:
        return experiment_from_dict(raw)
    except ConfigurationError as err:
        raise ExperimentFileError(path, err.key, err.value, err.allowed) from err
