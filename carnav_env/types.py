"""Small value types shared by the sensors, the grid and the perception pipeline.

``GnssFix`` and ``Attitude`` are what the receiver and the IMU report (their own
conventions: geodetic position, NED yaw), ``ScanPoints`` is one scan in the planar
world frame, and :class:`PackedLayout` names the blocks of the packed float64
constants that the compiled kernels take in one array.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray


class GnssFix(NamedTuple):
    """One GNSS receiver output: the antenna's geodetic position and its stamp.

    A lost fix repeats the last measured position with ``valid=False`` and the
    stamp of that measurement, so ``t − stamp`` (:meth:`age`) grows while the
    fix is lost; a safety layer stops the vehicle on ``not valid`` or a large age.
    """

    lat_deg: float
    """Geodetic latitude of the antenna [deg]."""
    lon_deg: float
    """Longitude of the antenna [deg]."""
    h: float
    """Ellipsoidal height of the antenna [m]."""
    stamp: float
    """Time at which this position was measured [s]."""
    valid: bool
    """False when the receiver lost the fix (the position is the held, last one)."""

    def age(self, t: float) -> float:
        """Seconds since the position was measured, at time ``t`` [s]."""
        return t - self.stamp


class Attitude(NamedTuple):
    """IMU Euler angles in the IMU's own convention (ZYX, body FRD → NED), radians."""

    roll: float
    """Roll φ_r about the body x (forward) axis [rad]."""
    pitch: float
    """Pitch θ_p about the body y (right) axis [rad]."""
    yaw: float
    """Yaw ψ from true north towards east (clockwise seen from above), in [-π, π) [rad]."""


class ScanPoints(NamedTuple):
    """One scan mapped to the planar world frame (fresh arrays)."""

    points: NDArray[np.float64]
    """``(K, 2)`` world positions of the valid returns [m]."""
    heights: NDArray[np.float64]
    """``(K,)`` height of each return above the car-centre ground point [m]."""
    free_ends: NDArray[np.float64]
    """``(F, 2)`` world endpoints of the no-echo beams, at maximum range [m]."""
    origin: NDArray[np.float64]
    """``(2,)`` world position of the scanner (start of every beam) [m]."""


class PackedLayout:
    """Named blocks of one packed float64 vector, offsets derived from a ``(name, size)`` table.

    Compiled kernels take their constants in one array (each array argument costs
    about 0.1 µs to dispatch); the module that owns a layout reads its offsets
    (:meth:`start`) into module constants for its kernels, and :meth:`pack` checks
    every block's length, so a block that changes size fails loudly where it is packed.

    Args:
        blocks: ``(name, size)`` pairs, in order.
        tail: Name of an optional last block of any length (e.g. per-beam values).
    """

    def __init__(self, *blocks: tuple[str, int], tail: str | None = None) -> None:
        self._start: dict[str, int] = {}
        self._size: dict[str, int] = {}
        offset = 0
        for name, size in blocks:
            if name in self._start or not (isinstance(size, int) and size >= 1):
                raise ValueError(f"PackedLayout block {name!r} (size {size!r}) is invalid")
            self._start[name] = offset
            self._size[name] = size
            offset += size
        self.size = offset
        """Length of the fixed blocks (where the tail starts)."""
        self.tail = tail

    @property
    def names(self) -> tuple[str, ...]:
        """The fixed blocks' names, in order."""
        return tuple(self._start)

    def start(self, name: str) -> int:
        """Offset of block ``name`` (the tail starts at :attr:`size`)."""
        return self.size if name == self.tail else self._start[name]

    def stop(self, name: str) -> int:
        """End (exclusive) of the fixed block ``name``."""
        return self._start[name] + self._size[name]

    def pack(self, **blocks: ArrayLike) -> NDArray[np.float64]:
        """The packed vector of every block (scalars count as length-1 blocks).

        Raises:
            ValueError: a missing or unknown block, or a block of the wrong length.
        """
        want = set(self._start) | ({self.tail} if self.tail else set())
        if set(blocks) != want:
            raise ValueError(f"PackedLayout.pack: blocks {sorted(blocks)} != {sorted(want)}")
        parts = []
        for name in self._start:
            part = np.asarray(blocks[name], dtype=np.float64).reshape(-1)
            if part.shape[0] != self._size[name]:
                raise ValueError(
                    f"PackedLayout block {name!r} has {part.shape[0]} values, "
                    f"the layout says {self._size[name]}"
                )
            parts.append(part)
        if self.tail:
            parts.append(np.asarray(blocks[self.tail], dtype=np.float64).reshape(-1))
        return np.concatenate(parts)


__all__ = ["GnssFix", "Attitude", "ScanPoints", "PackedLayout"]
