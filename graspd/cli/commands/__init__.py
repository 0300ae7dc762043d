"""One module per ``graspd`` sub-command; each has ``add_parser(subparsers)`` and ``run(args)``."""
