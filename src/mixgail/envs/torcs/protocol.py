"""The lockstep protocol between Python and the bridge robot (``bridge.cpp``).

One Unix SEQPACKET socket pair per TORCS process (no ports, nothing in the file system);
messages keep their boundaries, so each ``recv`` is exactly one message.

* Once per process the robot sends a text **hello** (protocol version, track name, length,
  width and the names of the raw values), then waits for the first ``RESET``.
* Every 0.02 s of simulated time the robot sends a **reply** (:data:`REPLY_DTYPE` layout):
  four int32 (kind, end, events, steps), the 29 float32 observation values plus one pad, and
  the raw float64 values named in the hello. It then blocks for a **command**
  (:data:`COMMAND` layout, 64 bytes): ``STEP`` with steer/throttle/brake, ``RESET`` with the
  next start pose, or ``QUIT``.

The layouts here and in ``bridge.cpp`` must agree; the hello's version number guards that.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

PROTOCOL_VERSION = 2

OP_STEP, OP_RESET, OP_QUIT = 1, 2, 3
KIND_STEP, KIND_FIRST = 1, 2

COMMAND = struct.Struct("<ii7d")
"""op, pad, steer, throttle, brake, start_distance (m, NaN: the grid), start_lateral (m, +
left), start_heading (rad, + left), start_offset (m added to the start distance)."""
assert COMMAND.size == 64
STEP_ACTION = struct.Struct("<3d")
"""steer, throttle, brake of a STEP, written into a packed COMMAND at
:data:`STEP_ACTION_OFFSET` (the rest of a STEP is constant)."""
STEP_ACTION_OFFSET = 8

REPLY_HEADER = struct.Struct("<4i")
"""kind, end, events, steps."""
OBS_DIM = 29
OBS_OFFSET = REPLY_HEADER.size
RAW_OFFSET = OBS_OFFSET + 4 * (OBS_DIM + 1)

# Why an episode ended (reply ``end``), as numbered in bridge.cpp.
END_NONE, END_WALL, END_OFFTRACK, END_BACKWARDS, END_STALL = 0, 1, 2, 3, 4
END_FINISHED, END_DAMAGE, END_FUEL, END_TORCS, END_FAILURE = 5, 6, 7, 8, 9
END_NAMES = ("", "wall", "offtrack", "backwards", "stall", "finished", "damage", "fuel",
             "torcs", "failure")
"""``END_FAILURE`` is Python's: the TORCS process died or stopped answering (truncation)."""

# Event bits (reply ``events``).
EV_WALL, EV_CAR, EV_OFFTRACK, EV_TORCS_GONE = 1, 2, 4, 8


def reply_dtype(num_raw: int) -> np.dtype:
    """The packed numpy record of one reply with ``num_raw`` raw values (for batch parsing)."""
    return np.dtype([("kind", "<i4"), ("end", "<i4"), ("events", "<i4"), ("steps", "<i4"),
                     ("obs", "<f4", (OBS_DIM,)), ("pad", "<f4"), ("raw", "<f8", (num_raw,))])


@dataclass(frozen=True)
class Hello:
    """What the robot says once per process."""

    version: int
    track: str
    length: float
    """Track length along the centre line, m."""
    width: float
    """Main track width, m."""
    nseg: int
    raw_names: tuple[str, ...]

    @property
    def reply_size(self) -> int:
        """Bytes of one reply."""
        return RAW_OFFSET + 8 * len(self.raw_names)

    def raw_index(self, name: str) -> int:
        """Index of a raw value by name."""
        return self.raw_names.index(name)


def parse_hello(data: bytes) -> Hello:
    """Parse the robot's hello text.

    Raises:
        ValueError: not a hello of this protocol version.
    """
    text = data.decode("ascii", errors="replace")
    fields: dict[str, str] = {}
    first = True
    for line in text.splitlines():
        key, _, value = line.partition(" ")
        if first:
            if key != "mixgail-bridge":
                raise ValueError(f"not a mixgail bridge hello: {text[:60]!r}")
            fields["version"] = value
            first = False
        elif key == "end":
            break
        else:
            fields[key] = value
    version = int(fields.get("version", "0"))
    if version != PROTOCOL_VERSION:
        raise ValueError(f"bridge protocol {version}, expected {PROTOCOL_VERSION}: "
                         "rebuild it with `mixgail torcs install`")
    if int(fields["obs"]) != OBS_DIM:
        raise ValueError(f"bridge sends {fields['obs']} observation values, expected {OBS_DIM}")
    return Hello(version=version, track=fields["track"], length=float(fields["length"]),
                 width=float(fields["width"]), nseg=int(fields["nseg"]),
                 raw_names=tuple(fields["raw"].split()))


def pack_step(steer: float, throttle: float, brake: float) -> bytes:
    """A STEP command."""
    return COMMAND.pack(OP_STEP, 0, steer, throttle, brake, 0.0, 0.0, 0.0, 0.0)


def pack_reset(distance: float, lateral: float, heading: float, offset: float = 0.0) -> bytes:
    """A RESET command: start the next episode ``distance + offset`` m from the start line
    (``distance`` NaN: the grid position), ``lateral`` m left of the centre line, turned
    ``heading`` rad left."""
    return COMMAND.pack(OP_RESET, 0, 0.0, 0.0, 0.0, distance, lateral, heading, offset)


QUIT = COMMAND.pack(OP_QUIT, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
