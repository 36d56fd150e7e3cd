"""The edits that carry Sinergym 2.1.3's 5Zone IDF (EnergyPlus 9.5) to EnergyPlus 25.2's input format.

pyenergyplus ships no IDFVersionUpdater, so the version transitions this one model needs
are written out here, each with the EnergyPlus release that made it necessary. They
move fields, never change a value the model sets: a field inserted is empty (EnergyPlus'
default), a field removed no longer exists in 25.2. :func:`transition_idf` applies them
to the IDF objects; ``training.env.building`` then converts the result with EnergyPlus
25.2's own ``--convert-only``. The test ``tests/test_training_building.py`` compares the
prepared model with the 2.1.3 IDF field by field and allows exactly these edits (by
:data:`TRANSITIONS`) and the per-episode ones.

Transitions (IDF field positions 1-based, as in the Input Output Reference):

* ``Version`` 9.5 -> 25.2.
* ``BuildingSurface:Detailed``: 22.1 added "Space Name" as field 5 (after "Zone Name");
  empty = the zone's one space, as before.
* ``AirLoopHVAC:OutdoorAirSystem``: 23.1 removed field 4 "Availability Manager List
  Name" (an outdoor air system now follows its air loop's availability, which here is
  that same list, ``VAV Sys 1 Avail List``).
* ``Coil:Cooling:DX:TwoSpeed``: 23.1 added "2017" and "2023 Rated Evaporator Fan Power Per
  Volume Flow Rate" after each speed's rated air flow (fields 7-8 and, after the shift,
  21-22); empty = EnergyPlus' default (773.3 and 934.4 W/(m3/s)), which only enter the
  rating reports (SEER/EER), not the simulation.
* ``People``: 9.6 renamed the mean radiant temperature option "ZoneAveraged" to
  "EnclosureAveraged" (field 13; the same calculation).
"""
from __future__ import annotations

from dataclasses import dataclass
from collections.abc import Iterable

from training.env.idf import FieldDifference, IdfObject

#: The EnergyPlus version of the target format.
TARGET_VERSION = "25.2"


@dataclass(frozen=True)
class Transition:
    """One field edit of the 9.5 -> 25.2 transition.

    Attributes
    ----------
    kind : object class.
    action : ``"insert"`` (empty fields before ``field``), ``"remove"`` (the field at
        ``field``) or ``"rename"`` (value ``old`` -> ``new`` at ``field``).
    field : 1-based position in the object as it is when the edit applies (edits of
        one class apply in table order).
    count : fields inserted.
    old, new : the renamed value.
    release : EnergyPlus release that made the edit necessary.
    reason : what changed.
    """

    kind: str
    action: str
    field: int
    count: int = 1
    old: str = ""
    new: str = ""
    release: str = ""
    reason: str = ""


TRANSITIONS: tuple[Transition, ...] = (
    Transition("BuildingSurface:Detailed", "insert", 5, release="22.1",
               reason="new field 'Space Name' after 'Zone Name' (empty: the zone's one space)"),
    Transition("AirLoopHVAC:OutdoorAirSystem", "remove", 4, release="23.1",
               reason="field 'Availability Manager List Name' removed (the air loop's list applies)"),
    Transition("Coil:Cooling:DX:TwoSpeed", "insert", 7, count=2, release="23.1",
               reason="new fields '2017/2023 Rated Evaporator Fan Power Per Volume Flow Rate' (high "
                      "speed; empty: defaults, used by rating reports only)"),
    Transition("Coil:Cooling:DX:TwoSpeed", "insert", 21, count=2, release="23.1",
               reason="the same two fields for the low speed"),
    Transition("People", "rename", 13, old="ZoneAveraged", new="EnclosureAveraged", release="9.6",
               reason="'Mean Radiant Temperature Calculation Type' option renamed (same calculation)"),
)


def transition_idf(objects: Iterable[IdfObject], source_version: str = "9.5") -> list[IdfObject]:
    """The objects of a 9.5 IDF edited to 25.2's input format (see the module docstring).

    Raises
    ------
    ValueError
        The IDF is not version ``source_version``, or a renamed field holds another
        value than expected (the table would not fit the model).
    """
    out = []
    for obj in objects:
        if obj.kind.upper() == "VERSION":
            if not obj.fields or obj.fields[0].strip() != source_version:
                raise ValueError(f"the IDF is version {obj.fields[:1]}, not {source_version}")
            out.append(IdfObject(obj.kind, (TARGET_VERSION,)))
            continue
        fields = list(obj.fields)
        for t in TRANSITIONS:
            if t.kind.upper() != obj.kind.upper():
                continue
            i = t.field - 1
            if t.action == "insert":
                fields[i:i] = [""] * t.count
            elif t.action == "remove":
                del fields[i]
            elif t.action == "rename":
                if fields[i].lower() not in (t.old.lower(), t.new.lower()):
                    raise ValueError(f"{obj.kind} {obj.name}: field {t.field} is {fields[i]!r}, expected {t.old!r}")
                if fields[i].lower() == t.old.lower():
                    fields[i] = t.new
            else:
                raise ValueError(f"unknown transition action {t.action!r}")
        out.append(IdfObject(obj.kind, tuple(fields)))
    return out


@dataclass(frozen=True)
class AllowedDifference:
    """A difference between the prepared model and the 2.1.3 IDF that is allowed, and why.

    Attributes
    ----------
    kind : object class (upper case matches).
    field : 1-based field, or 0 for the whole object (present in one model only).
    reason : why the prepared model differs there.
    """

    kind: str
    field: int
    reason: str


#: Every way the prepared 2.1.3 model (``prepare_model`` of building ``5zone``, written back to
#: IDF by EnergyPlus 25.2's converter) may differ from the 2.1.3 IDF after :data:`TRANSITIONS`.
#: ``tests/test_training_building.py`` lists every difference and fails on any not named here
#: (and on a row no difference uses).
PREPARED_DIFFERENCES: tuple[AllowedDifference, ...] = (
    AllowedDifference("Version", 0, "EnergyPlus 25.2 input (9.5 -> 25.2)"),
    AllowedDifference("RunPeriod", 0, "per episode: one RunPeriod for the episode's window, on 1991's weekdays as "
                      "EnergyPlus ran the model's (it corrects 'Monday' to 1991's Tuesday), without a year field so "
                      "windows may cross New Year; weather-file holidays and daylight saving off (the Tucson "
                      "TMY3 has none)"),
    AllowedDifference("Timestep", 0, "per episode: 1 or 4 steps per hour (Sinergym set it per environment too)"),
    AllowedDifference("SizingPeriod:DesignDay", 0, "per episode: the design days of the base weather (Tucson) from "
                      "its EPW header, so the HVAC is sized once for the base climate (Sinergym 2.1.3 took them "
                      "from the weather's .ddy file; the model's own are Pittsburgh's)"),
    AllowedDifference("Site:Location", 0, "per episode: the base weather's site (Tucson; the model's is Pittsburgh)"),
    AllowedDifference("Output:Variable", 0, "outputs dropped: values are read through the EnergyPlus API"),
    AllowedDifference("Output:VariableDictionary", 0, "outputs dropped"),
    AllowedDifference("Output:Surfaces:Drawing", 0, "outputs dropped"),
    AllowedDifference("OutputControl:Table:Style", 0, "outputs dropped"),
    AllowedDifference("Output:Table:SummaryReports", 0, "outputs dropped"),
    AllowedDifference("AirTerminal:SingleDuct:VAV:Reheat", 18,
                      "'Maximum Flow Fraction During Reheat' AutoCalculate is written 'Autosize' by EnergyPlus "
                      "25.2's converter (epJSON has one keyword for both; the same calculated value)"),
)


def allowed_difference(kind: str, field: int) -> AllowedDifference | None:
    """The :data:`PREPARED_DIFFERENCES` row that allows a difference at (class, field), if any."""
    for row in PREPARED_DIFFERENCES:
        if row.kind.upper() == kind.upper() and row.field == field:
            return row
    return None


def transition_differences(original: list[IdfObject], transitioned: list[IdfObject]
                           ) -> list[tuple[FieldDifference, Transition]]:
    """Every field :func:`transition_idf` changed, each with its :data:`TRANSITIONS` row.

    Undoes the transitions on ``transitioned`` object by object (inserted fields must be
    empty; a removed field is restored from ``original``) and checks the result equals
    ``original`` exactly, so nothing else was changed.

    Raises
    ------
    ValueError
        An object differs in anything the table does not name.
    """
    if len(original) != len(transitioned):
        raise ValueError(f"{len(original)} objects before the transition, {len(transitioned)} after")
    out: list[tuple[FieldDifference, Transition]] = []
    for o, t in zip(original, transitioned, strict=True):
        if o.kind.upper() == "VERSION":
            continue  # the version itself: PREPARED_DIFFERENCES' "Version" row
        fields: list[str] = list(t.fields)
        key = o.key()
        for tr in reversed([x for x in TRANSITIONS if x.kind.upper() == o.kind.upper()]):
            i = tr.field - 1
            if tr.action == "insert":
                if any(fields[i:i + tr.count]):
                    raise ValueError(f"{o.kind} {o.name}: inserted fields {tr.field}.. are not empty")
                del fields[i:i + tr.count]
                out.extend((FieldDifference(*key, tr.field + k, None, ""), tr) for k in range(tr.count))
            elif tr.action == "remove":
                fields.insert(i, o.fields[i])
                out.append((FieldDifference(*key, tr.field, o.fields[i], None), tr))
            elif fields[i] != o.fields[i]:
                out.append((FieldDifference(*key, tr.field, o.fields[i], fields[i]), tr))
                fields[i] = o.fields[i]
        if tuple(fields) != o.fields or t.kind != o.kind:
            raise ValueError(f"{o.kind} {o.name}: the transition changed more than its table says")
    return out
