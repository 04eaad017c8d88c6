"""The shared vocabulary of both phases: antigens (Table 1), behaviours (Table 2), reinforcement
(Table 4), the blob finder, the control loop, the `Robot` seam, the metrics and the seed file."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("seedtool")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

MAX_SEED = (1 << 63) - 1  # every --seed: a seed file stores it as a signed 64-bit integer (docs/seedfile.md)
