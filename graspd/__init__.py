"""graspd: vision-guided grasp synthesis and execution for the Barrett Hand."""

__version__ = "0.1.0"
