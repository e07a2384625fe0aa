"""The tuner's episodes: a sampled taker's handover from the moment the object is presented.

What the release thresholds decide happens from the presentation on; the acquire at home,
the transport to the person and a bump on the way (``phase = "transport"``) only cost time
(about half of a sampled episode's cycles). So by default the tuner runs each sampled taker
as a **presentation episode**: the same scenario with the object picked up at the handover
pose itself (``handover.pick_position_m`` = ``handover.position_m``: the sensor is zeroed
and the object grasped and identified there, by the same controller, and the transport has
no length) and without the transport's actions. Everything from the presentation on (the
person's timeline, the simulator's errors, the controller) is the scenario's; the time limit
keeps the same time after the presentation (:data:`PRESENT_AT_PICK_BY_S` instead of the
population's ``present_by_s``, both with the same slack over when the presentation begins).

A presentation episode is a scenario file like any other: ``handover demo --scenario FILE``
runs it bit for bit, and ``handover tune --exact`` runs it per candidate in full. Its draws
are the taker's (same seed, same people), but its noise from the presentation on is not the
same sequence as in the episode from home (the simulator's generators ran through fewer
cycles); ``handover tune --from-home`` runs the episodes from home instead, and
docs/tuning.md compares the two over 2,000 takers.
"""

from __future__ import annotations

from typing import Any

from handover.config import from_mapping
from handover.tune.population import Population
from handover.world.scenario import Scenario, check_timeline

#: Episode start to the first presentation when the object is picked at the handover pose
#: [s]: zeroing 0.2 s, the gripper's 0.15-0.3 s and the acquire's two 0.2 s settles (0.77-
#: 0.83 s measured), with the slack ``present_by_s`` (4.2 s) keeps over a transport from
#: home (the presentation begins 3.6-3.7 s in).
PRESENT_AT_PICK_BY_S = 1.4


def presentation_mapping(mapping: dict[str, Any], population: Population) -> dict[str, Any]:
    """The presentation episode of a sampled taker's scenario mapping (a new mapping): picked
    at the handover pose, no transport actions, the same time after the presentation."""
    shape = population.episode
    actions = mapping["taker"]["actions"]
    present = [a for a in actions if a.get("phase", "present") != "transport"]
    bumps = len(actions) - len(present)
    before_s = shape.present_by_s + bumps * shape.bump_delay_s
    limit_s = round(mapping["time_limit_s"] - before_s + PRESENT_AT_PICK_BY_S, 1)
    handover = dict(mapping["handover"])
    handover["pick_position_m"] = [float(c) for c in handover["position_m"]]
    return {
        **mapping,
        "time_limit_s": max(limit_s, 1.0),
        "handover": handover,
        "taker": {"actions": [dict(a) for a in present]},
    }


def mapping_scenario(mapping: dict[str, Any], source: str) -> Scenario:
    """A scenario mapping validated as a file would be (``source`` names it in errors)."""
    scenario = from_mapping(Scenario, mapping, source=source)
    check_timeline(scenario, source)
    return scenario
