"""exo-ilc: dynamics and iterative learning control of upper-limb rehabilitation exoskeletons."""

__version__ = "0.1.0"
