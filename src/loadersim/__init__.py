"""loadersim: MuJoCo co-simulation of a wheel loader's working mechanism under swappable controllers."""

__version__ = "0.1.0"
