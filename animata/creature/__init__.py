"""The creature room: the built-in salamander and loading any MJCF creature (docs/creature.md)."""

from animata.creature.loader import (
    CreatureInfo,
    attach_creature,
    creature_spec,
    load_creature,
    summary,
)
from animata.creature.salamander import salamander_xml

__all__ = [
    "CreatureInfo",
    "attach_creature",
    "creature_spec",
    "load_creature",
    "salamander_xml",
    "summary",
]
