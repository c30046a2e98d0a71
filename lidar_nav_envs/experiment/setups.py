"""The experiment's named setups: each an :class:`~lidar_nav_envs.rl.AgentConfig` override; a
setup of one's own encoder (:class:`EncoderSetup`) and the learned pole-blind control of each."""

from __future__ import annotations

import re
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from lidar_nav_envs.encoders import resolve_encoder
from lidar_nav_envs.rl import AgentConfig

CONTROL_SUFFIX = "-pole-blind"
"""What an :class:`EncoderSetup`'s name gets for the name of its learned pole-blind control."""


def pole_blind_control(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The learned pole-blind control of a setup: the same observation and encoder, the target
    pole left out of every scan (still reached and rewarded), so the agent can only learn to
    explore the room. A setup's latent carries usable pole information only where its agent
    beats this control."""
    return {**overrides, "target_in_scan": False}


PAPER_SETUPS: dict[str, dict[str, Any]] = {
    # the batched engine has no end-to-end encoder: stable-baselines3 trains this one
    "no-pretraining": {"observation": "range-encoder", "encoder": None, "engine": "sb3"},
    "range-vae": {"observation": "latent", "encoder": "range-vae-simple-k16"},
    "image-vae": {"observation": "latent", "encoder": "image-vae-simple-k16"},
    "image-beta-vae": {"observation": "latent", "encoder": "image-vae-simple-k16-beta3"},
    "oracle-observation": {"observation": "oracle", "encoder": None},
}
"""The paper's four setups plus the privileged-state ceiling."""

POLE_ENCODER = "range-vae-simple-k16-small-objects-x20"
"""The bundled range VAE whose latent carries the target pole (a weighted likelihood)."""

IMAGE_POLE_ENCODER = "image-vae-simple-k16-small-objects-x1000"
"""The bundled image VAE whose latent carries the target pole (a weighted likelihood)."""

_POLE_SETUP: dict[str, Any] = {"observation": "latent", "encoder": POLE_ENCODER}
_IMAGE_POLE_SETUP: dict[str, Any] = {"observation": "latent", "encoder": IMAGE_POLE_ENCODER}

EXTRA_SETUPS: dict[str, dict[str, Any]] = {
    "range-vae-small-objects": _POLE_SETUP,
    "image-vae-small-objects": _IMAGE_POLE_SETUP,
    "learned-pole-blind": pole_blind_control(_POLE_SETUP),
    "image-vae-small-objects" + CONTROL_SUFFIX: pole_blind_control(_IMAGE_POLE_SETUP),
}
"""Beyond the paper: the latents of a range and an image VAE that carry the pole, and their
learned pole-blind controls (:func:`pole_blind_control`: what exploring the room alone
achieves): ``learned-pole-blind`` of the range one, which every setup without a control of its
own is compared with, and ``image-vae-small-objects-pole-blind`` of the image one, which
:func:`control_of` pairs with ``image-vae-small-objects`` where an experiment has both."""

SETUPS: dict[str, dict[str, Any]] = {**PAPER_SETUPS, **EXTRA_SETUPS}
"""Every named setup (``lidar-nav experiment --setups``)."""

DEFAULT_SETUPS: tuple[str, ...] = (
    "range-vae-small-objects",
    "learned-pole-blind",
    "range-vae",
    "image-vae",
)
"""What the experiment trains when no setup is named: the latent that carries the pole, the
learned control every other setup is compared with, and the paper's range and image VAEs, all on
the batched engine (the end-to-end ``no-pretraining``, on stable-baselines3 at a few env steps
per second, only when named)."""

LEARNED_CONTROL = "learned-pole-blind"
"""The bundled control: every setup without a control of its own is compared with it, where an
experiment has it."""

RENAMED_SETUPS: dict[str, str] = {"raw-vae": "range-vae"}
"""Setup names used before 0.1.0 -> their names; an old one is refused with the new name."""

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


@dataclass(frozen=True)
class EncoderSetup:
    """A setup of one's own encoder in the paper's experiment, trained beside the bundled ones
    (``lidar-nav experiment --setup NAME=ENCODER``).

    It comes with its own learned pole-blind control, :attr:`control` (``NAME-pole-blind``),
    made as the bundled control is made from the bundled encoder that carries the pole
    (:data:`LEARNED_CONTROL` from ``range-vae-small-objects``): the same encoder and agent on
    scans without the target pole (:func:`pole_blind_control`). A control on the setup's own
    encoder sees the same latent distribution of the same rooms, so the difference between
    the two is the pole information the agent draws from that encoder, not a difference
    between encoders; the report compares the setup with it (``against_learned_control``).

    Attributes:
        name: the setup's name: its folder in the experiment folder and its row in the curves,
            summary and figure; letters, digits, ``.``, ``_`` and ``-``, not ending in
            ``-pole-blind``, and neither it nor its control's name a bundled setup's.
        encoder: an encoder spec (:func:`lidar_nav_envs.encoders.resolve_encoder`): a bundled
            model's name, ``package.module:attribute`` (importable wherever the jobs run), or
            a model exported by ``lidar-nav export-vae`` (``FOLDER/NAME``).
        total_steps: environment steps per seed, of the setup and of its control alike (so
            the two compare at the same steps); ``None``: the base config's.
    """

    name: str
    encoder: str
    total_steps: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.fullmatch(self.name):
            raise ValueError(
                f"the setup name {self.name!r} must be letters, digits, '.', '_' or '-' (it "
                "names a folder), starting with a letter or digit"
            )
        if self.name.endswith(CONTROL_SUFFIX):
            raise ValueError(
                f"the setup name {self.name!r} ends in {CONTROL_SUFFIX!r}, which names the "
                f"controls; the control of a setup NAME is NAME{CONTROL_SUFFIX}"
            )
        if not isinstance(self.encoder, str) or not self.encoder.strip():
            raise ValueError(f"the setup {self.name!r} needs an encoder spec, got {self.encoder!r}")
        if self.total_steps is not None and (
            isinstance(self.total_steps, bool)
            or not isinstance(self.total_steps, int)
            or self.total_steps < 1
        ):
            raise ValueError(
                f"the setup {self.name!r}: total_steps must be a positive integer, got "
                f"{self.total_steps!r}"
            )

    @property
    def control(self) -> str:
        """The name of its learned pole-blind control (``NAME-pole-blind``)."""
        return self.name + CONTROL_SUFFIX

    def setups(self) -> dict[str, dict[str, Any]]:
        """The setup and its control, as :data:`SETUPS`-like overrides."""
        overrides: dict[str, Any] = {"observation": "latent", "encoder": self.encoder}
        if self.total_steps is not None:
            overrides["total_steps"] = self.total_steps
        return {self.name: overrides, self.control: pole_blind_control(overrides)}


def _encoder_error(setup: EncoderSetup) -> str | None:
    """Why ``setup.encoder`` does not resolve to an encoder, or ``None`` where it does."""
    try:
        resolve_encoder(setup.encoder)
    except KeyError as error:  # an unknown bundled name: the message lists the bundled models
        return str(error.args[0]) if error.args else str(error)
    except (ValueError, TypeError, ImportError, OSError) as error:
        return str(error)
    return None


def with_encoder_setups(
    setups: Mapping[str, Mapping[str, Any]], encoder_setups: Sequence[EncoderSetup]
) -> dict[str, dict[str, Any]]:
    """``setups`` and every encoder setup with its control, in that order.

    Raises:
        ValueError: an encoder setup's name or its control's is a bundled setup's (or an old
            one), another setup's, or given twice; or its encoder does not resolve (the
            message says as what it was tried).
    """
    taken: dict[str, str] = {
        **{name: "is already a setup of this experiment" for name in setups},
        **{name: "is a bundled setup's name" for name in (*SETUPS, *RENAMED_SETUPS)},
    }
    merged = {name: dict(overrides) for name, overrides in setups.items()}
    for setup in encoder_setups:
        if not isinstance(setup, EncoderSetup):
            raise TypeError(f"encoder_setups holds {setup!r}, not an EncoderSetup")
        for name in (setup.name, setup.control):
            if name in taken:
                what = f"its control {name!r}" if name == setup.control else repr(name)
                raise ValueError(
                    f"the setup {setup.name!r}: {what} {taken[name]}; give it another name"
                )
        problem = _encoder_error(setup)
        if problem is not None:
            tried = (
                "as package.module:attribute"
                if ":" in setup.encoder
                else "as a bundled model's name and as a model exported into FOLDER/NAME"
            )
            raise ValueError(
                f"the setup {setup.name!r}: its encoder {setup.encoder!r} does not resolve "
                f"(tried {tried}): " + " ".join(problem.split())
            )
        taken.update({name: "is given twice" for name in (setup.name, setup.control)})
        merged.update(setup.setups())
    return merged


def is_control(setup: str) -> bool:
    """Whether ``setup`` is a learned pole-blind control (:data:`LEARNED_CONTROL` or a name
    ending in :data:`CONTROL_SUFFIX`)."""
    return setup == LEARNED_CONTROL or setup.endswith(CONTROL_SUFFIX)


def control_of(setup: str, names: Collection[str]) -> str | None:
    """The learned pole-blind control that ``setup`` is compared with in an experiment of the
    setups ``names``: its own (``NAME-pole-blind``, an :class:`EncoderSetup`'s) where there is
    one, else :data:`LEARNED_CONTROL` where the experiment has it; ``None`` for a control."""
    if is_control(setup):
        return None
    own = setup + CONTROL_SUFFIX
    if own in names:
        return own
    return LEARNED_CONTROL if LEARNED_CONTROL in names else None


def setup_config(base: AgentConfig, overrides: dict[str, Any]) -> AgentConfig:
    """``base`` with a setup's fields; a setup that trains its encoder end to end runs on
    stable-baselines3 (the batched engine has no end-to-end encoder) unless it names an engine."""
    from lidar_nav_envs.rl import END_TO_END_ENCODERS

    if overrides.get("observation", base.observation) in END_TO_END_ENCODERS:
        overrides = {"engine": "sb3", **overrides}
    return replace(base, **overrides)
