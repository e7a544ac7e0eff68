"""Bake to an error budget: ``shading.method: auto`` (stage "choose").

Which settings meet an RMSE on a scene depends on the scene: open ground is
exact with few directions, street canyons and tree crowns need more, and on
some scenes rays are cheaper.  So auto measures rather than guesses, on the
texels the error estimate would sample (:func:`baker.error_estimate.sample_texels`):

* the reference: each sampled texel traced twice with independent seeds
  (:func:`baker.error_estimate.traced_pair`, seeds other than the ray bake's,
  so an Embree candidate is judged against rays it does not share);
* every candidate of :func:`candidates` bakes the same texels, timed; its
  error is :func:`baker.error_estimate.estimate_error` against the
  reference, and its full-bake time the sample's time scaled to all texels;
* :func:`choose` climbs each method's ladder until a candidate meets the
  target, and :func:`pick` takes the cheapest whose RMSE interval lies
  wholly at or below it; when none does, the most accurate, with a note.

The buffer's own model decides how far the horizon goes: where it is exact
(a height field) the fewest directions meet the target and no ray is cast
beyond the sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .error_estimate import ErrorEstimate

#: horizon candidates, directions per texel
HORIZON_DIRECTIONS = (8, 16, 32, 64, 128)

#: Embree candidates, rays per texel
RAY_SAMPLES = (16, 32, 64, 128, 256, 512, 1024)


@dataclass
class Candidate:
    """One setting auto may choose, with what it measured."""

    method: str
    #: ``{"directions": K}`` or ``{"samples": S}``
    settings: dict
    estimate: ErrorEstimate | None = None
    #: the sample's seconds scaled to every texel of the bake
    predicted_seconds: float = 0.0

    @property
    def label(self) -> str:
        return " ".join([self.method] + [f"{k}={v}" for k, v in self.settings.items()])

    def to_dict(self) -> dict:
        return {"method": self.method, "settings": dict(self.settings),
                "estimate": None if self.estimate is None else self.estimate.to_dict(),
                "predicted_seconds": self.predicted_seconds}


def candidates() -> list[list[Candidate]]:
    """Every setting auto weighs, as one ladder per method, cheapest first: the horizon
    search at :data:`HORIZON_DIRECTIONS`, Embree at :data:`RAY_SAMPLES`."""
    return [[Candidate("horizon", {"directions": k}) for k in HORIZON_DIRECTIONS],
            [Candidate("embree", {"samples": s}) for s in RAY_SAMPLES]]


def choose(measure: Callable[[Candidate], None], target_rmse: float
           ) -> tuple[Candidate, str, list[Candidate]]:
    """Climb each ladder of :func:`candidates`, measuring as it goes, and :func:`pick`.

    A ladder stops at its first candidate that meets the target (the next
    ones cost more), and at one predicted to take longer than the cheapest
    that met it so far.

    Parameters
    ----------
    measure : callable(Candidate)
        Sets the candidate's ``estimate`` and ``predicted_seconds``.
    target_rmse : float

    Returns
    -------
    (chosen, reason, every candidate measured)
    """
    measured: list[Candidate] = []
    best_seconds = float("inf")
    for ladder in candidates():
        for candidate in ladder:
            measure(candidate)
            measured.append(candidate)
            if candidate.predicted_seconds > best_seconds:
                break
            if candidate.estimate.rmse_high <= target_rmse:
                best_seconds = min(best_seconds, candidate.predicted_seconds)
                break
    chosen, reason = pick(measured, target_rmse)
    return chosen, reason, measured


def pick(measured: list[Candidate], target_rmse: float) -> tuple[Candidate, str]:
    """The cheapest candidate whose 99% RMSE interval lies at or below ``target_rmse``,
    or, when none does, the one with the lowest estimated RMSE; and why, in words."""
    meeting = [c for c in measured if c.estimate.rmse_high <= target_rmse]
    if meeting:
        chosen = min(meeting, key=lambda c: c.predicted_seconds)
        return chosen, (f"the cheapest of {len(meeting)} candidate(s) of {len(measured)} "
                        f"weighed whose estimated RMSE (99% up to "
                        f"{chosen.estimate.rmse_high:.4f}) meets the target {target_rmse:g}; "
                        f"predicted {chosen.predicted_seconds:.2f} s")
    chosen = min(measured, key=lambda c: c.estimate.rmse)
    return chosen, (f"no candidate's estimated RMSE meets the target {target_rmse:g}; the "
                    f"most accurate of {len(measured)} weighed, {chosen.estimate.rmse:.4f} "
                    f"(99% up to {chosen.estimate.rmse_high:.4f}), was chosen")
