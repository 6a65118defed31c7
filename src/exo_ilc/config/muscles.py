"""The muscle groups of MyoSuite's arm by name: what a scenario's muscle keys may name.

Data, not the model: the scenario's schema (:mod:`exo_ilc.config.schema`) checks names
against it without loading MuJoCo, and the musculoskeletal plant (:mod:`exo_ilc.sim.myo`)
applies tone and spasticity to the muscles it lists.
"""

from __future__ import annotations

__all__ = ["MUSCLE_GROUPS"]

#: Muscle groups of myoarm_r (MoBL-ARMS names) for tone and spasticity. Muscles that cross
#: locked joints only (SUP, PQ and the hand's: no moment arm on any coordinate left) are
#: removed from the model; a group's tone or reflex acts on the muscles it still has.
MUSCLE_GROUPS = {
    "shoulder": (
        "DELT1", "DELT2", "DELT3", "SUPSP", "INFSP", "SUBSC", "TMIN", "TMAJ",
        "PECM1", "PECM2", "PECM3", "LAT1", "LAT2", "LAT3", "CORB",
    ),
    "elbow_flexors": ("BIClong", "BICshort", "BRA", "BRD"),
    "elbow_extensors": ("TRIlong", "TRIlat", "TRImed", "ANC"),
    "forearm": ("SUP", "PT", "PQ"),
    "wrist": ("ECRL", "ECRB", "ECU", "FCR", "FCU", "PL"),
}  # fmt: skip
