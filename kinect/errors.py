"""The one error type of the kinect layer (devices, take files, dataset files)."""

from convert.errors import DancecapError


class KinectError(DancecapError):
    """A take or dataset file that cannot be read, or a device that fails."""


class DamagedTake(KinectError):
    """A take with frames whose checksum fails, refused (``open_take(damaged="refuse")``)."""
