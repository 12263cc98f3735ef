"""Constants of the CTRNN "tag & reward" brain (thesis §4.1).

Every value here is documented, with its source or the evidence behind it,
in docs/model.md. A BrainParams is shared by every agent of a batch. The
defaults are the one brain of every experiment, the vat's and the embodied
ones' alike (docs/model.md, "One model").
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

DA_SHAPES = ("tick", "impulse")
NOISE_REFERENCES = ("signal", "fixed", "input")
WEIGHT_RULES = ("magnitude", "signed")
FREEZE_ON = ("any", "excitatory", "input")


@dataclass(frozen=True)
class BrainParams:
    # CTRNN (Eq. 4.1)
    h: float = 0.01                 # Euler step, simulated seconds
    tau: float = 0.1                # node time constant (all nodes)
    theta: float = -4.0             # node bias (all nodes)
    input_current: float = 10.0     # I on the input node while proximity is detected
    steps_per_tick: int = 10        # Euler steps between sensor/noise/output updates (§4.1.2)
    # Noise (§4.1.1): white Gaussian on hidden-node inputs, SNR against a reference power
    snr_db: float = 10.0            # float("inf") switches the noise off
    # "signal": each node's own input power; "fixed": noise_reference_power; "input": the stimulus current the
    # input node receives at the tick (I^2 under stimulus, so no noise without one)
    noise_reference: str = "signal"
    noise_reference_power: float = 1.0
    # with noise_reference "signal": the node's input is measured through its current weights ("current": the
    # signal the node receives now, so the noise grows with what it has learned; the one model) or through its
    # initial ones ("initial": the noise follows the network's activity only; the default until study v5);
    # docs/model.md, decision 1
    noise_signal_weights: str = "current"
    noise_correlation_s: float = 0.0  # 0: a fresh draw every tick; > 0: Ornstein-Uhlenbeck with this correlation time
    # Tag & reward (Eqs. 4.3-4.6)
    dy_time_unit_s: float = 0.0315   # dy in CA is the rate of change per this many seconds (h = per-step change)
    tau_c: float = 2.0              # eligibility-tag time constant, s
    tau_d: float = 0.2              # dopamine time constant, s
    w_max: float = 10.0             # weight magnitude ceiling
    inhibitory_plasticity: bool = True  # inhibitory weights learn (in magnitude) like excitatory ones
    da_shape: str = "impulse"       # a DA delivery is a Dirac impulse (d jumps by DA) or is held for one tick
    # Eq. 4.6 on each weight's magnitude within [|w_init|, w_max] (inhibitory weights grow more inhibitory), or
    # "signed": on its value within [w_init, w_max] (reward moves an inhibitory weight towards 0 and beyond)
    weight_rule: str = "magnitude"
    # the freeze of §4.1.1 ("while any of the weights hold this maximum value, all weights in the network stop
    # increasing"): "any" weight at |w| = w_max, or only an "excitatory" one holding +w_max (an inhibitory weight
    # at -w_max is clipped there but does not stop the others); "input": only an input weight (from the input
    # node) at w_max, a diagnostic, not a reading of the thesis; docs/model.md, decision 4
    freeze_on: str = "excitatory"
    # Output control (Eq. 4.2)
    theta_out: float = 0.3
    theta_diff: float = 1.1
    rest_iterations: int = 40       # fixed-point iterations for the resting activation ||y||

    def __post_init__(self) -> None:
        positive = ("h", "tau", "dy_time_unit_s", "tau_c", "tau_d", "w_max", "noise_reference_power", "theta_diff")
        for name in positive:
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"BrainParams.{name} must be > 0, got {value!r}")
        if not self.noise_correlation_s >= 0:
            raise ValueError("BrainParams.noise_correlation_s must be >= 0")
        if self.steps_per_tick < 1 or self.rest_iterations < 1:
            raise ValueError("BrainParams.steps_per_tick and rest_iterations must be >= 1")
        if self.noise_reference not in NOISE_REFERENCES:
            raise ValueError(f"BrainParams.noise_reference must be one of {NOISE_REFERENCES}, "
                             f"got {self.noise_reference!r}")
        if self.weight_rule not in WEIGHT_RULES:
            raise ValueError(f"BrainParams.weight_rule must be one of {WEIGHT_RULES}, got {self.weight_rule!r}")
        if self.freeze_on not in FREEZE_ON:
            raise ValueError(f"BrainParams.freeze_on must be one of {FREEZE_ON}, got {self.freeze_on!r}")
        if self.noise_signal_weights not in ("initial", "current"):
            raise ValueError("BrainParams.noise_signal_weights must be 'initial' or 'current', "
                             f"got {self.noise_signal_weights!r}")
        if self.da_shape not in DA_SHAPES:
            raise ValueError(f"BrainParams.da_shape must be one of {DA_SHAPES}, got {self.da_shape!r}")

    @property
    def noise_std(self) -> float:
        """Standard deviation of the additive noise: reference power / 10^(SNR/10)."""
        ref = self.noise_reference_power if self.noise_reference == "fixed" else 1.0
        return (ref / 10 ** (self.snr_db / 10)) ** 0.5

    @property
    def noise_measured(self) -> bool:
        return self.noise_reference == "signal"

    @property
    def tick_s(self) -> float:
        return self.h * self.steps_per_tick

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "BrainParams":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown brain parameter(s): {', '.join(sorted(unknown))}")
        return cls(**data)

    def replace(self, **changes) -> "BrainParams":
        return dataclasses.replace(self, **changes)
