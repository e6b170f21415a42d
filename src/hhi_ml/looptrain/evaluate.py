"""Each round's decoder in the closed loop on the held-out trials, beside the human and the admittance.

The same measures as ``hhi-ml playback mode=closed_loop trials=test`` (:mod:`hhi_ml.playback.session`),
with the same leaders (``Setup.seed``, the playback's seed) and sensor noise: a round's
numbers are those that playback of its decoder reports. The leaders and the simulated human
are integrated once; every round reuses them (the human's path is what curvature r compares with).
"""

from __future__ import annotations

from dataclasses import dataclass

from hhi_ml.playback import session
from hhi_ml.playback.followers import DecoderFollower

MEASURES = ("completed_fraction", "rms_force_n", "lag_ms", "curvature_corr")


@dataclass
class HeldOut:
    """The held-out trials' world, leaders and references (human, admittance) of one participant."""

    world: dict
    trials: list
    setup: session.Setup
    prepared: tuple  # (leader tracks, simulated humans): the decoder's curvature is measured against the human's
    references: dict

    @classmethod
    def prepare(cls, world: dict, trials, setup: session.Setup, admittance=None) -> "HeldOut":
        """``world``: the participant's own (``session.world_of``); ``admittance``: a fitted
        admittance follower (``session.fit_admittance``), or None."""
        followers = {"admittance": admittance} if admittance is not None else {}
        prepared = session.prepare([(world, list(trials))], setup)[0]
        out = session.closed_loop(followers, world, trials, setup, human=True, prepared=prepared)
        refs = {name: session.summarize(rows) for name, rows in out["rows"].items()}
        return cls(world, list(trials), setup, prepared, session.json_safe(refs))

    def measure(self, decoder) -> dict:
        """The decoder's closed-loop summary (medians over the held-out trials) and its rows."""
        out = session.closed_loop({"decoder": DecoderFollower(decoder)}, self.world, self.trials, self.setup,
                                  human=True, prepared=self.prepared)
        rows = out["rows"]["decoder"]
        return {"summary": session.json_safe(session.summarize(rows)), "trials": session.json_safe(rows)}
