"""cabletrans: cable-suspended payload transport with teams of Crazyflies."""

__version__ = "0.1.0"
