"""Parameters of ``mixgail/Torcs-v0`` and the TORCS files they turn into.

:class:`TorcsConfig` is validated on construction (``MixgailError`` for bad values; an unknown
track or car lists the installed ones). It writes the three files a TORCS run reads: the race
config (one track, two identical practice races that the robot cycles through forever), the
driver file (car model and a pinned skill level) and ``raceengine.xml``; and the robot's
episode rules as environment variables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from mixgail.errors import MixgailError

__all__ = ["TorcsConfig", "SKILL_LEVELS", "DEFAULT_TRACK", "DEFAULT_CAR"]

SKILL_LEVELS = ("rookie", "amateur", "semi-pro", "pro")
"""TORCS's driver skill levels. Below ``pro`` the simulation adds tyre grip and scales damage
down (simuv2's skid and damage factors), so the level is always written explicitly."""
DEFAULT_TRACK = "g-track-1"
DEFAULT_CAR = "car1-trb1"
RACE_NAME = "mixgail practice"
LAPS = 100000
"""Race length given to TORCS: never reached, episodes end by our rules or a RESET."""


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


@dataclass(frozen=True)
class TorcsConfig:
    """Parameters of ``mixgail/Torcs-v0`` (SI units; speeds in km/h as in TORCS)."""

    track: str = DEFAULT_TRACK
    """An installed TORCS track (``mixgail torcs doctor`` or :func:`installed_tracks`)."""
    car: str = DEFAULT_CAR
    """An installed car model (``car1-trb1``, the car of the SCR championship, by default)."""
    skill_level: str = "pro"
    """TORCS skill level of the driver: ``pro`` is the plain physics (no extra grip)."""
    start_distance: float | None = None
    """Start, m from the start line along the track (None: the track's grid, just before it)."""
    start_lateral: float = 0.0
    """Start offset from the centre line, m (+ left)."""
    start_heading: float = 0.0
    """Start heading relative to the track direction, rad (+ left)."""
    start_distance_noise: float = 0.0
    """Uniform noise on the start distance, +- m (drawn from the env's ``np_random``)."""
    start_lateral_noise: float = 0.5
    """Uniform noise on the lateral start offset, +- m."""
    start_heading_noise: float = 0.02
    """Uniform noise on the start heading, +- rad."""
    damage_factor: float = 1.0
    """TORCS's damage factor (0: collisions do no damage)."""
    max_damage: float | None = None
    """End the episode when the car's damage exceeds this (TORCS units; None: TORCS's 10000)."""
    fuel: float | None = None
    """Fuel at the start, litres (None: the car's default; capped at the tank)."""
    fuel_factor: float = 1.0
    """TORCS's fuel consumption factor (0: no consumption)."""
    max_laps: int | None = None
    """End the episode (terminated, "finished") after this many laps' distance."""
    offtrack_margin: float = 0.0
    """The car's centre may go this far (m) past a track edge before the episode ends."""
    end_on_wall: bool = True
    """End the episode when the car touches a wall."""
    stall_speed: float = 5.0
    """Below this forward speed (km/h) a step counts as stalled."""
    stall_steps: int = 250
    """Terminate after this many stalled steps in a row (5 s of 0.02 s steps)."""
    backward_steps: int = 50
    """Terminate after this many steps in a row pointing against the track (1 s)."""
    backward_distance: float = 20.0
    """Terminate when the car falls this far (m) behind the furthest point it reached."""

    def __post_init__(self) -> None:
        def check(cond: bool, msg: str) -> None:
            if not cond:
                raise MixgailError(f"Torcs-v0: {msg}")

        check(isinstance(self.track, str) and self.track != "",
              f"track must be a track name, got {self.track!r}")
        check(isinstance(self.car, str) and self.car != "",
              f"car must be a car name, got {self.car!r}")
        check(self.skill_level in SKILL_LEVELS,
              f"skill_level must be one of {', '.join(SKILL_LEVELS)}, got {self.skill_level!r}")
        check(self.start_distance is None or _num(self.start_distance),
              f"start_distance must be a finite number or None, got {self.start_distance!r}")
        for name in ("start_lateral", "start_heading", "start_distance_noise",
                     "start_lateral_noise", "start_heading_noise", "damage_factor",
                     "fuel_factor", "offtrack_margin", "stall_speed", "backward_distance"):
            v = getattr(self, name)
            check(_num(v), f"{name} must be a finite number, got {v!r}")
        for name in ("start_distance_noise", "start_lateral_noise", "start_heading_noise",
                     "damage_factor", "fuel_factor", "offtrack_margin", "stall_speed"):
            check(getattr(self, name) >= 0, f"{name} must be >= 0, got {getattr(self, name)}")
        check(abs(self.start_heading) + self.start_heading_noise < math.pi / 2,
              "start_heading (+ noise) must point forwards (|heading| < pi/2)")
        check(self.backward_distance > 0, f"backward_distance must be > 0 m, got "
              f"{self.backward_distance}")
        check(self.max_damage is None or (_num(self.max_damage) and self.max_damage > 0),
              f"max_damage must be a number > 0 or None, got {self.max_damage!r}")
        check(self.fuel is None or (_num(self.fuel) and self.fuel > 0),
              f"fuel must be a number of litres > 0 or None, got {self.fuel!r}")
        check(self.max_laps is None or (_int(self.max_laps) and self.max_laps >= 1),
              f"max_laps must be an int >= 1 or None, got {self.max_laps!r}")
        for name in ("stall_steps", "backward_steps"):
            v = getattr(self, name)
            check(_int(v) and v >= 1, f"{name} must be an int >= 1, got {v!r}")
        check(isinstance(self.end_on_wall, bool), f"end_on_wall must be a bool, got "
              f"{self.end_on_wall!r}")

    def check_installed(self, tracks: dict[str, str], cars: list[str]) -> str:
        """The track's category; raises for a track or car that is not installed."""
        if self.track not in tracks:
            raise MixgailError(f"Torcs-v0: unknown track {self.track!r}; installed tracks: "
                               f"{', '.join(sorted(tracks))}")
        if self.car not in cars:
            raise MixgailError(f"Torcs-v0: unknown car {self.car!r}; installed cars: "
                               f"{', '.join(sorted(cars))}")
        return tracks[self.track]

    def as_dict(self) -> dict[str, Any]:
        """The parameters as a plain dict."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    # ------------------------------------------------------------------ TORCS files
    def race_xml(self, category: str) -> str:
        """The race config: one track, two identical practice races (the robot rewinds the
        engine's race counter, so resets never run out of races)."""
        max_dmg = 10000.0 if self.max_damage is None else self.max_damage
        races = "".join(
            f'<section name="{i}"><attstr name="name" val={quoteattr(RACE_NAME)}/></section>'
            for i in (1, 2))
        return f"""<?xml version="1.0" encoding="UTF-8"?>
<!DOCTYPE params SYSTEM "params.dtd">
<params name="mixgail" type="param" mode="mw">
  <section name="Header">
    <attstr name="name" val="mixgail"/>
    <attstr name="description" val="mixgail Torcs-v0"/>
    <attnum name="priority" val="10"/>
  </section>
  <section name="Tracks">
    <attnum name="maximum number" val="1"/>
    <section name="1">
      <attstr name="name" val={quoteattr(self.track)}/>
      <attstr name="category" val={quoteattr(category)}/>
    </section>
  </section>
  <section name="Races">{races}</section>
  <section name={quoteattr(RACE_NAME)}>
    <attnum name="laps" val="{LAPS}"/>
    <attstr name="type" val="practice"/>
    <attstr name="starting order" val="drivers list"/>
    <attstr name="restart" val="yes"/>
    <attstr name="display mode" val="results only"/>
    <attstr name="display results" val="no"/>
    <attnum name="fuel consumption factor" val="{self.fuel_factor!r}"/>
    <attnum name="damage factor" val="{self.damage_factor!r}"/>
    <attnum name="maximum dammage" val="{max_dmg!r}"/>
    <section name="Starting Grid">
      <attnum name="rows" val="1"/>
      <attnum name="distance to start" val="10"/>
      <attnum name="initial speed" unit="km/h" val="0"/>
      <attnum name="initial height" unit="m" val="0.2"/>
    </section>
  </section>
  <section name="Drivers">
    <attnum name="maximum number" val="1"/>
    <section name="1">
      <attnum name="idx" val="0"/>
      <attstr name="module" val="mixgail"/>
    </section>
  </section>
</params>
"""

    def driver_xml(self) -> str:
        """The robot's driver file: its car and its (pinned) skill level."""
        return f"""<?xml version="1.0" encoding="UTF-8"?>
<!DOCTYPE params SYSTEM "params.dtd">
<params name="mixgail" type="robotdef">
  <section name="Robots">
    <section name="index">
      <section name="0">
        <attstr name="name" val="mixgail"/>
        <attstr name="desc" val="mixgail lockstep bridge"/>
        <attstr name="team" val="mixgail"/>
        <attstr name="author" val="mixgail"/>
        <attstr name="car name" val={quoteattr(self.car)}/>
        <attstr name="type" val="robot"/>
        <attstr name="skill level" val={quoteattr(self.skill_level)}/>
        <attnum name="race number" val="1"/>
      </section>
    </section>
  </section>
</params>
"""

    @staticmethod
    def raceengine_xml() -> str:
        """``config/raceengine.xml`` of the local folder (it must exist): the modules."""
        return """<?xml version="1.0" encoding="UTF-8"?>
<!DOCTYPE params SYSTEM "params.dtd">
<params name="" type="template" mode="mw">
  <section name="Modules">
    <attstr name="track" val="track"/>
    <attstr name="simu" val="simuv2"/>
    <attstr name="graphic" val="ssggraph"/>
  </section>
</params>
"""

    def robot_env(self) -> dict[str, str]:
        """The robot's episode rules and car settings (``MIXGAIL_*`` variables)."""
        env = {
            "MIXGAIL_OFFTRACK_MARGIN": repr(float(self.offtrack_margin)),
            "MIXGAIL_STALL_SPEED": repr(float(self.stall_speed)),
            "MIXGAIL_STALL_STEPS": str(self.stall_steps),
            "MIXGAIL_BACKWARD_STEPS": str(self.backward_steps),
            "MIXGAIL_BACKWARD_DISTANCE": repr(float(self.backward_distance)),
            "MIXGAIL_MAX_LAPS": str(self.max_laps or 0),
            "MIXGAIL_MAX_DAMAGE": repr(float(self.max_damage or 0.0)),
            "MIXGAIL_FUEL": repr(float(self.fuel if self.fuel is not None else -1.0)),
            "MIXGAIL_END_ON_WALL": "1" if self.end_on_wall else "0",
        }
        return env

    def write_files(self, local: Path, race_file: Path, category: str) -> None:
        """Write raceengine.xml and the driver file under ``local`` and the race config."""
        (local / "config").mkdir(parents=True, exist_ok=True)
        (local / "config" / "raceengine.xml").write_text(self.raceengine_xml())
        drv = local / "drivers" / "mixgail"
        drv.mkdir(parents=True, exist_ok=True)
        (drv / "mixgail.xml").write_text(self.driver_xml())
        race_file.write_text(self.race_xml(category))
