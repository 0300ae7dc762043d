"""Clients of the control socket that show the daemon: the live page and the metrics exporter."""
