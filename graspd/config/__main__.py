"""``python -m graspd.config`` prints the default configuration (``config/graspd.toml``)."""

from graspd.config.loader import render_toml

print(render_toml(), end="")
