"""The six controller configurations of the paper's simulation study (§IV), as feature flags.

| preset   | aoa_limit | drag_term | aoa_effectiveness | switching |
|----------|-----------|-----------|-------------------|-----------|
| BASE     |           |           |                   |           |
| AOS-A    |     x     |           |                   |           |
| AOS-D    |           |     x     |                   |           |
| AOS-E    |           |           |         x         |           |
| AOS-SW   |           |           |                   |     x     |
| AOS-E-SW |     x     |     x     |         x         |     x     |  (= SAOS)

The paper defines AOS-E as "BASE + effectiveness matrix using AoA" and AOS-E-SW as "AOS-E + control
switching ... which includes AoA constraint, the drag term, and force calculations based on AoA";
we read AOS-E literally (only the AoA-based lift/drag) and AOS-E-SW as all four modifications,
which is also what the original code's "ALL FEATURES ON" call switches on.
All presets share one set of gains and weights.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FeatureFlags:
    aoa_limit: bool = False          # theta_max = (alpha_max - alpha) + theta in the allocation bounds
    drag_term: bool = False          # dD/dalpha in the pitch column of G
    aoa_effectiveness: bool = False  # L, dL/dalpha, dD/dalpha from the AoA polar (else pitch model)
    switching: bool = False          # reduced 2-axis allocation when thrust pins at zero
    reduced_axes: str = ""           # the preset's own reduced variant ("xy"/"yz"); "": the aircraft file's
    height_float: bool = False       # reduced xy problem keeps the height row, weighted by how far the
                                     # height has floated beyond switching.height_float_m


PRESETS: dict[str, FeatureFlags] = {
    "BASE": FeatureFlags(),
    "AOS-A": FeatureFlags(aoa_limit=True),
    "AOS-D": FeatureFlags(drag_term=True),
    "AOS-E": FeatureFlags(aoa_effectiveness=True),
    "AOS-SW": FeatureFlags(switching=True),
    "AOS-E-SW": FeatureFlags(aoa_limit=True, drag_term=True, aoa_effectiveness=True, switching=True),
}
PRESETS["SAOS"] = PRESETS["AOS-E-SW"]
# Beyond the paper (docs/controller.md "SAOS-F"): SAOS with the xy variant and a bounded height float.
PRESETS["SAOS-F"] = FeatureFlags(aoa_limit=True, drag_term=True, aoa_effectiveness=True, switching=True,
                                 reduced_axes="xy", height_float=True)

PAPER_PRESETS = ("BASE", "AOS-A", "AOS-D", "AOS-E", "AOS-SW", "AOS-E-SW")
FLYABLE_PRESETS = (*PAPER_PRESETS, "SAOS-F")     # what the runtime switches between, in this order


def preset_flags(name: str) -> FeatureFlags:
    try:
        return PRESETS[name.upper()]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; expected one of {', '.join(PRESETS)}") from None
