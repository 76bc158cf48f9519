"""Presets: named, documented filter chains that reproduce the frame selections other projects use.

Each preset is a chain of filter plugins with fixed parameters, a few named parameters that set
the chain's filters, and at most one random share (what `--keep-random` sets; 0 switches it off):

- `paper`: the paper's recipe, the default of `datacur filter` (valid, route-policy tfpp,
  skip-first 10, label-change keeping 14% of the rest);
- `tfpp-loader`: what TF++'s Leaderboard 2.0 loader feeds the model (tfpp-routes, route-policy
  tfpp, tfpp-frames);
- `drivelm-keyframes`: DriveLM-CARLA's keyframes of PDM-Lite data (drivelm-routes, skip-first,
  drivelm-keyframes).

docs/presets.md gives each rule, its source and where datacur differs. `datacur.filtering.preset_chain`
resolves a preset into the steps `filter_manifest` runs (and records it in the lineage).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from datacur.errors import PluginError
from datacur.params import Param, normalise_key
from datacur.plugins import FILTERS, load_plugin
from datacur.wording import did_you_mean

#: A (filter name, parameter name) of a preset's chain.
Target = tuple[str, str]


@dataclass(frozen=True)
class Preset:
    """A named chain: `chain` (filter, fixed parameters) in order; `parameters` maps each preset
    parameter to the filter parameters it sets; `random_share` is the one `--keep-random` sets."""

    name: str
    description: str
    chain: tuple[tuple[str, Mapping[str, Any]], ...]
    parameters: Mapping[str, tuple[Target, ...]]
    random_share: Target | None
    source: str

    def param(self, name: str) -> Param:
        """The declared parameter behind preset parameter `name` (its kind, default, bounds), named
        as the preset names it."""
        filter_name, key = self.parameters[name][0]
        declared = next(p for p in load_plugin(FILTERS, filter_name).params if p.name == key)
        fixed = dict(self.chain)[filter_name].get(key, declared.default)
        return Param(
            name,
            declared.kind,
            fixed,
            declared.help,
            declared.minimum,
            declared.maximum,
            declared.exclusive_maximum,
            declared.choices,
        )

    def entries(self, values: Mapping[str, Any] | None = None) -> list[tuple[str, dict[str, Any]]]:
        """The chain as (filter, raw parameters), with preset parameters `values` (strings from a
        spec or typed values) set on their filters. PluginError for an unknown parameter."""
        chain = [(name, dict(fixed)) for name, fixed in self.chain]
        for key, value in (values or {}).items():
            name = normalise_key(key)
            if name not in self.parameters:
                known = ", ".join(self.parameters) or "none"
                raise PluginError(f"preset {self.name!r} has no parameter {key!r} (parameters: {known})")
            for filter_name, parameter in self.parameters[name]:
                for entry, raw in chain:
                    if entry == filter_name:
                        raw[parameter] = value
        return chain

    def describe(self) -> str:
        """The preset as `datacur presets` lists it: name and one-line description, then its chain,
        random share, parameters and source."""
        lines = [f"{self.name}: {self.description}"]
        chain = [name + "".join(f":{k}={v}" for k, v in fixed.items()) for name, fixed in self.chain]
        lines.append(f"    chain: {', '.join(chain)}")
        share = f"{self.random_share[0]}:{self.random_share[1]}" if self.random_share else "none"
        lines.append(f"    random share (--keep-random): {share}")
        lines.extend(f"    {self.param(name).describe()}" for name in self.parameters)
        lines.append(f"    source: {self.source}")
        return "\n".join(lines)


def _same(*names: str, on: str) -> dict[str, tuple[Target, ...]]:
    """Preset parameters named as the parameters of filter `on` they set."""
    return {name: ((on, name),) for name in names}


PAPER = Preset(
    name="paper",
    description="the paper's recipe, datacur filter's default: valid frames of the routes TF++ accepts "
    "from frame 10 on, label changes plus a random share of the rest",
    chain=(("valid", {}), ("route-policy", {}), ("skip-first", {}), ("label-change", {})),
    parameters={
        "keep_random": (("label-change", "keep_random"),),
        "speed_threshold": (("label-change", "speed_threshold"),),
        "angle_threshold": (("label-change", "angle_threshold"),),
        "skip_first": (("skip-first", "frames"),),
        "route_policy": (("route-policy", "policy"),),
    },
    random_share=("label-change", "keep_random"),
    source="Zimmerlin et al., Hidden Biases of End-to-End Driving Datasets (docs/curation-rules.md)",
)

TFPP_LOADER = Preset(
    name="tfpp-loader",
    description="what TF++'s Leaderboard 2.0 loader trains on: repetitions, towns, TF++'s route rule, "
    "frames skip_first .. from the count of LiDAR files",
    chain=(("tfpp-routes", {}), ("route-policy", {"policy": "tfpp"}), ("tfpp-frames", {})),
    parameters={
        **_same("num_repetitions", "val_towns", "validation", on="tfpp-routes"),
        **_same("skip_first", "seq_len", "pred_len", "use_wp_gru", "train_sampling_rate", on="tfpp-frames"),
    },
    random_share=None,
    source="autonomousvision/carla_garage, branch leaderboard_2, team_code/data.py (CARLA_Data)",
)

DRIVELM_KEYFRAMES = Preset(
    name="drivelm-keyframes",
    description="DriveLM-CARLA's keyframes of PDM-Lite routes: hazard, steer, speed or brake changes, "
    "plus 5% at random",
    chain=(("drivelm-routes", {}), ("skip-first", {}), ("drivelm-keyframes", {})),
    parameters={
        "skip_first": (("drivelm-keyframes", "skip_first"), ("skip-first", "frames")),
        **_same(
            "keep_random",
            "hazards",
            "use_steer",
            "steer_threshold",
            "speed_threshold",
            "moving_speed",
            on="drivelm-keyframes",
        ),
    },
    random_share=("drivelm-keyframes", "keep_random"),
    source="OpenDriveLab/DriveLM, branch DriveLM-CARLA, vqa_dataset/extract_keyframes.py",
)

#: Every preset by name, in the order `datacur presets` lists them.
PRESETS: dict[str, Preset] = {preset.name: preset for preset in (PAPER, TFPP_LOADER, DRIVELM_KEYFRAMES)}


def preset_names() -> list[str]:
    return list(PRESETS)


def get_preset(name: str) -> Preset:
    """The preset called `name`; PluginError with a did-you-mean and the known names otherwise."""
    if name in PRESETS:
        return PRESETS[name]
    hint = did_you_mean(name, list(PRESETS))
    raise PluginError(f"unknown preset {name!r}.{hint} Known presets: {', '.join(PRESETS)}.")


def describe_presets(names: list[str] | None = None) -> str:
    """Each preset (or those named) with its one-line description, chain and parameters."""
    return "\n\n".join(get_preset(name).describe() for name in names or preset_names())
